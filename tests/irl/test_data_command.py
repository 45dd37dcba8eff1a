"""irl/commands/data.py: the `atc-irl data` summary and figure, on the real arrivals."""

from __future__ import annotations

from collections import Counter
from types import SimpleNamespace

import matplotlib.image
import numpy as np
import pytest

from atc_env.data.airports import get_airport
from atc_env.data.cleaning import ArrivalOptions
from atc_env.errors import InputError
from irl.commands.cli import main
from irl.commands.data import distance_to_go, max_airborne, run
from irl.commands.options import DataCommand


def test_data_report_lfpg(lfpg_arrivals, tmp_path, capsys):
    summary = run(DataCommand(airport="LFPG", out=tmp_path / "out"))
    assert summary["arrivals"] == len(lfpg_arrivals)
    assert summary["runways"] == dict(sorted(Counter(f.runway for f in lfpg_arrivals).items()))
    # Most airborne at once, counted second by second independently.
    seconds = np.arange(min(f.t0 for f in lfpg_arrivals), max(f.t1 for f in lfpg_arrivals) + 1)
    inside = [(seconds >= f.t0) & (seconds <= f.t1) for f in lfpg_arrivals]
    assert summary["max_airborne"] == np.sum(inside, axis=0).max()
    assert summary["start"].startswith("2021-10-07 12:0") and summary["end"].startswith(
        "2021-10-07 14:5"
    )
    printed = capsys.readouterr().out
    assert (
        f"{len(lfpg_arrivals)} complete arrivals" in printed
        and "26L" in printed
        and "08R" in printed
    )
    png = tmp_path / "out" / "LFPG_arrivals.png"
    assert summary["png"] == str(png)
    image = matplotlib.image.imread(png)
    assert image.shape[0] > 400 and image.shape[1] > 800
    # Tracks coloured by runway: the picture holds many distinct colours, not a blank canvas.
    assert len(np.unique(image[..., :3].reshape(-1, 3), axis=0)) > 50
    assert not list((tmp_path / "out").glob("*.tmp*"))


def test_data_report_unknown_airport(tmp_path):
    with pytest.raises(ValueError, match="QQQQ"):
        run(DataCommand(airport="QQQQ", out=tmp_path / "out"))
    assert not (tmp_path / "out").exists()  # the airport is checked before anything is written


def test_cli_data_command(tmp_path, capsys):
    assert main(["data", "--airport", "LFPO", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "LFPO_arrivals.png").is_file()
    assert "LFPO" in capsys.readouterr().out
    assert main(["data", "--airport", "QQQQ", "--out", str(tmp_path)]) == 2
    assert "QQQQ" in capsys.readouterr().err


def test_max_airborne_against_brute_force():
    rng = np.random.default_rng(3)
    for _ in range(200):
        n = int(rng.integers(1, 15))
        t0 = rng.integers(0, 100, n).astype(float)
        t1 = t0 + rng.integers(0, 40, n)
        flights = [SimpleNamespace(t0=a, t1=b) for a, b in zip(t0, t1)]
        grid = np.arange(0, 141)
        counts = ((grid >= t0[:, None]) & (grid <= t1[:, None])).sum(axis=0)
        most, when = max_airborne(flights)
        assert most == counts.max()
        assert when == grid[np.argmax(counts)]
    assert max_airborne([])[0] == 0
    assert np.isnan(max_airborne([])[1])


def test_distance_to_go(lfpg_arrivals):
    airport = get_airport("LFPG")
    for f in lfpg_arrivals[::7]:
        d = distance_to_go(f, airport)
        end = airport.runway(f.runway)
        assert d[-1] == pytest.approx(np.hypot(f.x[-1] - end.x, f.y[-1] - end.y))
        assert np.all(np.diff(d) <= 0)
        assert (
            d[0] >= np.hypot(f.x[0] - end.x, f.y[0] - end.y) - 1e-6
        )  # never shorter than straight


def test_cli_data_from_a_folder_without_tables(tmp_path, capsys):
    # a directory of tables is many files (tests/data/test_multifile.py); one without any says so
    assert main(["data", "--data", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "holds no state-vector files" in err and err.count("\n") == 1


def test_data_summary_reports_the_drops(capsys, tmp_path):
    assert main(["data", "--airport", "LFPG", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "state vectors: of 284,505 rows" in out and "on the ground" in out and "stale" in out


def test_data_options_reach_the_loader(tmp_path):
    """--data-options.* are ArrivalOptions: a threshold no recorded arrival meets leaves none."""
    with pytest.raises(InputError, match="no complete arrivals"):
        run(
            DataCommand(
                airport="LFPG",
                out=tmp_path,
                data_options=ArrivalOptions(start_min_distance_m=500_000.0),
            )
        )
