"""`atc-irl`: the project's command line, generated from the commands' dataclasses
(irl/commands/options.py) with tyro: every field is a flag, nested configurations are nested
flags (`--train.planner.max-expansions`), and `--config FILE` (JSON or TOML) fills the same
fields first, the flags given with it overriding the file.

    atc-irl data      summary and PNG of the recorded arrivals at an airport
    atc-irl plan      plan one recorded arrival, PNG of plan versus recording
    atc-irl fly       fly a time window with planner agents in the env, animation + report
    atc-irl train     MaxEnt IRL: learn the routing and separation costs
    atc-irl evaluate  baseline versus learned cost on held-out flights, metrics.json + figures
    atc-irl crossval  every arrival held out once: K trainings, pooled figures with intervals
    atc-irl spacing   the spacing recorded pairs kept, per flow phase (spacing.json + spacing.png)
    atc-irl figures   a trained model's figures, drawn again into a folder

A command's module (irl/commands/train.py, ...) is imported only when it runs, so `atc-irl --help`
stays fast and a command's heavy imports (torch, numba) are paid only where needed.
"""

from __future__ import annotations

import importlib
import sys

import tyro

from irl.commands.options import COMMANDS, Command, read_config_file

DESCRIPTION = "Inverse optimal planning for air traffic control (Tolstaya et al., IROS 2019)."


def parse(argv: list[str]) -> Command:
    """The command `argv` asks for, as its dataclass: `--config FILE` read first, the flags over it.

    --help and input the parser rejects end in SystemExit (tyro prints the help or the problem);
    a config file it cannot use is an InputError."""
    if not argv or argv[0] not in COMMANDS:  # `atc-irl --help`, or no or an unknown command
        return tyro.extras.subcommand_cli_from_dict(
            COMMANDS, args=argv, prog="atc-irl", description=DESCRIPTION
        )
    name, rest = argv[0], argv[1:]
    cls = COMMANDS[name]
    path = config_path(rest)
    default = read_config_file(cls, path, missing=tyro.MISSING) if path is not None else None
    return tyro.cli(
        cls, args=rest, default=default, prog=f"atc-irl {name}", description=cls.__doc__
    )


def config_path(args: list[str]) -> str | None:
    """The value of `--config FILE` (or `--config=FILE`) among a command's arguments, if any."""
    found = None
    for k, arg in enumerate(args):
        if arg == "--config" and k + 1 < len(args):
            found = args[k + 1]
        elif arg.startswith("--config="):
            found = arg.split("=", 1)[1]
    return None if found in (None, "None") else found


def main(argv: list[str] | None = None) -> int:
    """Run one command. Bad input (the project's InputError, a ValueError of a config's own
    checks, an OS error on a file the user named) prints one line and exits 2; anything else is a
    bug and keeps its traceback. Flags the parser rejects (a value a config's checks refuse
    included) exit 2 with the parser's message."""
    argv = list(sys.argv[1:] if argv is None else argv)
    name = argv[0] if argv and argv[0] in COMMANDS else None
    try:
        try:
            command = parse(argv)
        except SystemExit as done:  # --help (0), or the parser said what it rejected (2)
            return done.code if isinstance(done.code, int) else 0 if done.code is None else 2
        # the command's own module: imported here, so that parsing and --help import no torch
        importlib.import_module(f"irl.commands.{name}").run(command)
    except (ValueError, OSError) as error:
        print(f"atc-irl {name}: error: {one_line(error)}", file=sys.stderr)
        return 2
    return 0


def one_line(error: BaseException) -> str:
    text = " ".join(str(error).split())
    if (
        isinstance(error, OSError)
        and error.filename is not None
        and str(error.filename) not in text
    ):
        text = f"{error.filename}: {text}"
    return text


if __name__ == "__main__":
    sys.exit(main())
