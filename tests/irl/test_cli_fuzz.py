"""Fuzzing the command line: `atc-irl data`, `plan` and `fly` argument values through
`irl.commands.cli.main` (issue 25).

Hypothesis draws each command's flags with valid and odd values (NaN, inf, negative, huge,
text where numbers go, missing files, a file where a folder goes, unknown flags). The invariant:
exit status 0, or 2 with the parser's message (tyro's box) or one line `atc-irl CMD: error: ...`;
never a traceback (any exception escaping `main` fails), no hang. Each case stays fast: the
tables are a two-arrival extract, `data` and `plan` draw no figure, `plan` gets small budgets, and
`fly` runs everything but the planner agents' rollout (`planners.agents.rollout._rollout` is
replaced by one that builds the env of its settings, renders nothing and flies no step).

    pytest tests/irl/test_cli_fuzz.py --hypothesis-profile=explore --hypothesis-show-statistics
"""

from __future__ import annotations

import gzip
import json
from datetime import timedelta

import numpy as np
import pandas as pd
import pytest
from conftest import fuzz_examples, no_hang
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from atc_env.data.readers import sample_path
from atc_env.envs import arrivals
from atc_env.separation import SeparationTracker
from irl.commands import data as data_command
from irl.commands import plan as plan_command
from irl.commands.cli import main

FUZZ = settings(
    max_examples=max(fuzz_examples() // 3, 20),
    deadline=timedelta(seconds=60),
    suppress_health_check=list(HealthCheck),
)
ODD = [
    "nan",
    "inf",
    "-inf",
    "-1",
    "0",
    "1e309",
    "1e-300",
    "abc",
    "",
    "None",
    "1,5",
    "9" * 30,
    "0x1f",
    "--out",
    "∞",
    "3 4",
]
START = 1633604455.0  # 2021-10-07T11:00:55Z, inside the embedded sample


def text(*valid: str, numbers: tuple[float, float] | None = None):
    """Flag values: the valid ones given, numbers of a range, or odd text."""
    options = [st.sampled_from(valid)] if valid else []
    if numbers is not None:
        options.append(st.floats(*numbers).map(repr))
        options.append(st.integers(int(numbers[0]), int(numbers[1])).map(str))
    return st.one_of(*options, *options, st.sampled_from(ODD))


OPTIONS = {  # --data-options.*: the data wing's own checks (ArrivalOptions)
    "--data-options.max-gap-s": text("600", "300", numbers=(-10, 5000)),
    "--data-options.min-points": text("60", "10", numbers=(-5, 500)),
    "--data-options.filter-window": text("31", "5", numbers=(-3, 99)),
    "--data-options.position-tolerance-m": text("1000", numbers=(-1, 1e5)),
    "--data-options.start-min-distance-m": text("100000", "50000", numbers=(-1, 3e5)),
    "--data-options.sample-dt": text("1", "5", numbers=(-1, 100)),
}
COMMON = {"--airport": text("LFPG", "lfpg", "LFPO", "XXXX"), **OPTIONS}
FLAGS = {
    "data": dict(COMMON),
    "plan": {
        **COMMON,
        "--flight": text("0", "1", "2", numbers=(-3, 10**6)),
        "--time-limit": text("0.05", "0.2", numbers=(-1, 0.3)),
        "--model": text("missing-model", "FILE", "DIR"),
    },
    "fly": {
        "--airport": COMMON["--airport"],
        "--start": text("2021-10-07T11:00:55", "tomorrow", str(START), numbers=(-1, 2e9)),
        "--duration": text("600", "3600", numbers=(-10, 4e6)),
        "--agents": text("all", "0", "2", numbers=(-3, 10**4)),
        "--time-limit": text("2", "None", numbers=(-1, 5)),
        "--max-expansions": text("20000", "None", numbers=(-5, 10**9)),
        "--separation-nm": text("3", "5", numbers=(-1, 200)),
        "--separation-ft": text("1000", numbers=(-1, 1e5)),
        "--slow-speeds": text("50", "50 75", "120", "-5"),
        "--frame-every": text("1", "4", numbers=(-2, 100)),
        "--seed": text("0", "7", numbers=(-5, 2**70)),
        "--soft-cylinders": text("learned", "minima", "neither"),
        "--model": text("missing-model", "FILE", "DIR"),
        "--constant-speed": st.just(None),
        "--baseline": st.just(None),
        "--soft-only": st.just(None),
    },
}
SWITCHES = {"--constant-speed", "--baseline", "--soft-only"}  # flags without a value


@pytest.fixture(scope="module")
def extract(tmp_path_factory) -> str:
    """Two LFPG arrivals of the embedded sample as a small csv (the fuzz fixture of
    test_fuzz.py)."""
    with gzip.open(sample_path(), "rt") as f:
        table = pd.DataFrame.from_records(json.load(f))
    table["icao24"] = table["icao24"].astype(str)
    path = tmp_path_factory.mktemp("cli") / "two.csv"
    table[table["icao24"].isin(("0101de", "44039e"))].to_csv(path, index=False)
    return str(path)


@pytest.fixture(scope="module", autouse=True)
def fast(extract, tmp_path_factory):
    """No figures in `data` and `plan`, no rollout in `fly`: the rest of each command runs."""
    patch = pytest.MonkeyPatch()
    patch.setattr(data_command, "plot_arrivals", lambda *args, **kwargs: None)
    patch.setattr(plan_command, "_draw", lambda *args, **kwargs: None)
    patch.setattr("planners.agents.rollout._rollout", fake_rollout)
    warm = tmp_path_factory.mktemp("warm")
    assert (
        main(["plan", "--data", extract, "--time-limit", "0.1", "--out", str(warm)]) == 0
    )  # numba compiled, data cached
    yield
    patch.undo()


def fake_rollout(
    settings: dict, cost, pilot: dict, seed: int, *, on_frame, lookahead: float, label: str, **_
) -> dict:
    """The rollout's env built from its settings (so they are checked as in a real run), no step
    flown."""
    env = arrivals.parallel_env(**settings)
    env.reset(seed=seed)
    if on_frame is not None:
        on_frame(np.zeros((8, 8, 3), dtype=np.uint8))
    summary = SeparationTracker(
        env.config.separation_xy, env.config.separation_z, lookahead
    ).summary()
    report = {
        "steps": 0,
        "seconds": 0.0,
        "seconds_per_aircraft": 0.0,
        "agents": [],
        "replayed": len(env.replay_names),
        "reached_goal": 0,
        "path_difference": {},
        **summary,
    }
    return {"report": report, "clock": np.array([env.start])}


@st.composite
def command_lines(draw, command: str):
    """(argv without --out and --data, the --data choice) for `command`."""
    flags = FLAGS[command]
    chosen = draw(st.lists(st.sampled_from(sorted(flags)), max_size=4, unique=True))
    argv = [command]
    for flag in chosen:
        value = draw(flags[flag])
        argv += (
            [flag]
            if flag in SWITCHES
            else [flag, *value.split(" ")]
            if flag == "--slow-speeds"
            else [flag, value]
        )
    if draw(st.integers(0, 9)) == 0:
        argv += draw(
            st.sampled_from([["--nope", "1"], ["--duration"], ["--agents", "2", "3"], ["extra"]])
        )
    # fly takes no data options, so the embedded sample (cached) costs it nothing: its window
    # holds more arrivals
    tables = ["sample"] * 3 if command == "fly" else ["extract"] * 3
    data = draw(
        st.sampled_from([*tables, "extract", "missing", "folder", "nomatch", "notes", "sample"])
    )
    out = draw(st.sampled_from(["folder", "folder", "folder", "file"]))
    return argv, data, out


def run(argv: list[str], data: str, out: str, extract: str, tmp, capsys) -> tuple[int, str]:
    where = tmp.mktemp("case")
    (where / "notes.txt").write_text("not a table\n")
    (where / "empty").mkdir()
    paths = {
        "extract": extract,
        "missing": str(where / "missing.csv"),
        "folder": str(where / "empty"),
        "nomatch": str(where / "nomatch*.csv"),
        "notes": str(where / "notes.txt"),
    }
    if data != "sample" or any(
        a.startswith("--data-options") for a in argv
    ):  # the sample under other options: minutes
        argv = [*argv, "--data", paths.get(data, extract)]
    if argv[0] == "plan" and "--time-limit" not in argv:
        argv += ["--time-limit", "0.2"]  # not the default 5 s
    argv = [{"FILE": str(where / "notes.txt"), "DIR": str(where / "empty")}.get(a, a) for a in argv]
    argv += ["--out", str(where / "notes.txt") if out == "file" else str(where / "out")]
    capsys.readouterr()
    with no_hang():
        code = main(argv)
    return code, capsys.readouterr().err


def check(command: str, code: int, err: str) -> None:
    assert code in (0, 2), (code, err)
    assert "Traceback" not in err
    if code == 2:
        lines = err.strip().splitlines()
        one_line = len(lines) == 1 and lines[0].startswith(f"atc-irl {command}: error: ")
        parser = bool(lines) and not err.startswith(
            "atc-irl"
        )  # tyro's box: the flag and what it takes
        assert one_line or parser, err
        event(f"{command}: exit 2 ({'one line' if one_line else 'parser'})")
    else:
        event(f"{command}: exit 0")


@FUZZ
@given(case=command_lines("data"))
def test_data_arguments(case, extract, tmp_path_factory, capsys):
    code, err = run(*case, extract, tmp_path_factory, capsys)
    check("data", code, err)


@FUZZ
@given(case=command_lines("plan"))
def test_plan_arguments(case, extract, tmp_path_factory, capsys):
    code, err = run(*case, extract, tmp_path_factory, capsys)
    check("plan", code, err)


@FUZZ
@given(case=command_lines("fly"))
def test_fly_arguments(case, extract, tmp_path_factory, capsys):
    code, err = run(*case, extract, tmp_path_factory, capsys)
    check("fly", code, err)
