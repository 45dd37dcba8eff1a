"""The `atc-irl` command line generated from the config dataclasses (irl/commands/cli.py,
irl/commands/options.py): config files through the real parser, the help, and the commands
that need no trained model (plan, fly, spacing)."""

from __future__ import annotations

import dataclasses
import json
import re
import typing
from pathlib import Path

import pytest
from PIL import Image

from atc_env.airspace import Airspace
from atc_env.data.cleaning import ArrivalOptions
from irl.commands.cli import main, parse
from irl.commands.fly import slow_speeds
from irl.commands.options import COMMANDS, FlyCommand, TrainCommand
from irl.config import TRAINING_PLANNER, TrainConfig

# Nested non-default settings, as a config file holds them (JSON null is TOML's "None").
SETTINGS = {
    "out": "models/m",
    "seed": 3,
    "workers": 2,
    "train": {
        "epochs": 5,
        "spread": None,
        "noise_std": [100, 100, 50.0],
        "planner": {
            "max_expansions": 200000,
            "guided_eps": [10, 5],
            "airspace": {"radius": 120000},
        },
    },
    "data_options": {"max_gap_s": 300},
}
TOML = """out = "models/m"
seed = 3
workers = 2

[train]
epochs = 5
spread = "None"
noise_std = [100, 100, 50.0]

[train.planner]
max_expansions = 200000
guided_eps = [10, 5]

[train.planner.airspace]
radius = 120000

[data_options]
max_gap_s = 300
"""
EXPECTED = TrainCommand(
    out=Path("models/m"),
    seed=3,
    workers=2,
    train=dataclasses.replace(
        TrainConfig(),
        epochs=5,
        spread=None,
        noise_std=(100.0, 100.0, 50.0),
        planner=TRAINING_PLANNER.replace(
            max_expansions=200_000, guided_eps=(10.0, 5.0), airspace=Airspace(radius=120_000.0)
        ),
    ),
    data_options=ArrivalOptions(max_gap_s=300.0),
)


@pytest.mark.parametrize("kind", ["json", "toml"])
def test_a_config_file_round_trips_through_the_parser_and_flags_override_it(tmp_path, kind):
    path = tmp_path / f"train.{kind}"
    path.write_text(json.dumps(SETTINGS) if kind == "json" else TOML)
    assert parse(["train", "--config", str(path)]) == dataclasses.replace(EXPECTED, config=path)
    overridden = parse(
        [
            "train",
            f"--config={path}",
            "--train.planner.max-expansions",
            "250000",
            "--seed",
            "4",
            "--train.no-plan-during-warmup",
            "--out",
            "elsewhere",
        ]
    )
    assert overridden == dataclasses.replace(
        EXPECTED,
        config=path,
        seed=4,
        out=Path("elsewhere"),
        train=dataclasses.replace(
            EXPECTED.train, planner=EXPECTED.train.planner.replace(max_expansions=250_000)
        ),
    )
    # the same settings as flags alone give the same command
    flags = parse(
        [
            "train",
            "--out",
            "models/m",
            "--seed",
            "3",
            "--workers",
            "2",
            "--train.epochs",
            "5",
            "--train.spread",
            "None",
            "--train.noise-std",
            "100",
            "100",
            "50",
            "--train.planner.max-expansions",
            "200000",
            "--train.planner.guided-eps",
            "10",
            "5",
            "--train.planner.airspace.radius",
            "120000",
            "--data-options.max-gap-s",
            "300",
        ]
    )
    assert flags == EXPECTED


def test_a_config_file_without_the_required_fields_leaves_them_to_the_flags(tmp_path, capsys):
    path = tmp_path / "train.json"
    path.write_text(json.dumps({"train": {"epochs": 3}}))
    assert parse(["train", "--config", str(path), "--out", "m"]).train.epochs == 3
    with pytest.raises(SystemExit):
        parse(["train", "--config", str(path)])  # --out is still required
    assert "--out" in capsys.readouterr().err


@pytest.mark.parametrize(
    "content, message",
    [
        ('{"train": {"epoch": 5}}', "unknown setting train.epoch"),
        (
            '{"train": {"planner": {"max_expansions": "many"}}}',
            r"train.planner.max_expansions must be int \| None, found 'many'",
        ),
        ('{"train": {"batch_size": 0}}', "train: batch_size must be a whole number >= 1"),
        ('{"train": 5}', "train must be an object of settings"),
        ('{"train": ', "is not valid JSON"),
        ("[1, 2]", "must hold an object"),
    ],
)
def test_a_bad_config_file_is_one_line(tmp_path, capsys, content, message):
    path = tmp_path / "bad.json"
    path.write_text(content)
    assert main(["train", "--config", str(path), "--out", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err
    assert (
        err.startswith("atc-irl train: error: ")
        and err.count("\n") == 1
        and re.search(message, err)
    ), err
    assert not (tmp_path / "m").exists()


def _flags(cls: type, prefix: str = "") -> list[str]:
    """Every leaf flag of a command's dataclass (nested configurations as nested flags)."""
    out = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        name = f"{prefix}{f.name.replace('_', '-')}"
        if dataclasses.is_dataclass(hints[f.name]):
            out += _flags(hints[f.name], f"{name}.")
        else:
            out.append(f"--{name}")
    return out


def _help(capsys, *argv: str) -> str:
    assert main([*argv, "--help"]) == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_flag_has_help_text_and_a_default(name, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")  # one column: each flag's help below it
    text = re.sub(r"[│╭╮╰╯─]", " ", _help(capsys, name))
    flags = _flags(COMMANDS[name])
    assert len(flags) == len(set(flags))
    for flag in flags:
        match = re.search(
            rf"\n\s*{re.escape(flag)}(?:, --[\w.-]+)? (.*?)(?=\n\s*--[\w.-]+[ ,\n]|\Z)", text, re.S
        )
        assert match, (name, flag)
        words = [
            w
            for w in re.sub(r"\((default: [^)]*|required)\)", "", match.group(1)).split()
            if not re.fullmatch(r"[\[\]{}|A-Z.,]+", w)
        ]  # the metavar (INT, {None}|PATH, [FLOAT ...]) is no help
        assert len(words) >= 2, (name, flag, match.group(1))  # a few words of help, not just a type
        assert "(default:" in match.group(1) or "(required)" in match.group(1), (name, flag)


def test_help_names_units_and_defaults(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "100")
    text = " ".join(re.sub(r"[│╭╮╰╯─]", " ", _help(capsys, "train")).split())
    assert (
        "--train.planner.max-expansions {None}|INT expansions over all passes (default: 150000)"
        in text
    )
    assert (
        "--data-options.max-gap-s FLOAT s, a silence longer than this splits one icao24 into two "
        "flights (default: 600.0)" in text
    )
    assert "--train.planner.time-limit {None}|FLOAT s of wall clock" in text
    listing = _help(capsys)  # `atc-irl --help` lists the commands
    for name in COMMANDS:
        assert name in listing


def test_fly_flags(tmp_path, capsys):
    assert parse(["fly", "--agents", "all"]).agents == "all" and parse(["fly"]).agents == 4
    assert parse(["fly", "--start", "2021-10-07T12:10:00"]).start == "2021-10-07T12:10:00"
    assert parse(["fly", "--start", "1633608600"]).start == 1633608600.0
    assert slow_speeds(FlyCommand()) == (50.0,)  # speed control unless told otherwise
    assert slow_speeds(FlyCommand(constant_speed=True)) == ()
    assert slow_speeds(parse(["fly", "--slow-speeds", "75"])) == (75.0,)
    assert main(["fly", "--constant-speed", "--slow-speeds", "50", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err == "atc-irl fly: error: --constant-speed and --slow-speeds exclude each other\n"


def test_fly_writes_an_animation_and_a_separation_report(tmp_path, busy_two, capsys):
    argv = [
        "fly",
        "--start",
        str(busy_two["start"]),
        "--duration",
        "600",
        "--agents",
        "2",
        "--time-limit",
        "None",
        "--max-expansions",
        "20000",
        "--frame-every",
        "8",
        "--out",
        str(tmp_path),
    ]
    assert main(argv) == 0
    assert "2 planner agents" in capsys.readouterr().out
    saved = json.loads((tmp_path / "separation.json").read_text())
    assert len(saved["agents"]) == 2 and all(a["reached_goal"] for a in saved["agents"])
    assert saved["recordings"]["loss_counts"].keys() == saved["loss_counts"].keys()
    with Image.open(tmp_path / "fly.gif") as gif:
        assert gif.n_frames == saved["steps"] // 8 + 2 - (saved["steps"] % 8 == 0) and gif.size == (
            500,
            500,
        )


def test_plan_command_draws_plan_against_recording(tmp_path, lfpg_arrivals, capsys):
    assert main(["plan", "--flight", "1", "--time-limit", "2", "--out", str(tmp_path)]) == 0
    assert "LFPG flight 1" in capsys.readouterr().out
    assert (tmp_path / "plan_LFPG_1.png").stat().st_size > 10_000
    assert main(["plan", "--flight", str(len(lfpg_arrivals)), "--out", str(tmp_path)]) == 2
    assert "out of range" in capsys.readouterr().err


def test_spacing_command(tmp_path, capsys):
    assert main(["spacing", "--airport", "LFPG", "--out", str(tmp_path)]) == 0
    assert "recorded pairs within 1,000 ft" in capsys.readouterr().out
    saved = json.loads((tmp_path / "spacing.json").read_text())
    assert saved["airport"] == "LFPG" and saved["table"]["all"]["under_3nm"] == 4
    assert saved["learned"] == {"v_xy_m": None, "v_z_m": None}
    assert (tmp_path / "spacing.png").read_bytes()[:4] == b"\x89PNG"
