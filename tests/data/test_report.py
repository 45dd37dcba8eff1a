"""atc_env.report: the `atc-irl data` summary and figure, on the real arrivals."""

from __future__ import annotations

from collections import Counter
from types import SimpleNamespace

import matplotlib.image
import numpy as np
import pytest

from atc_env.data.airports import get_airport
from atc_env.report import data_report, distance_to_go, max_airborne


def test_data_report_lfpg(lfpg_arrivals, tmp_path, capsys):
    summary = data_report("LFPG", None, tmp_path / "out")
    assert summary["arrivals"] == len(lfpg_arrivals)
    assert summary["runways"] == dict(sorted(Counter(f.runway for f in lfpg_arrivals).items()))
    # Most airborne at once, counted second by second independently.
    seconds = np.arange(min(f.t0 for f in lfpg_arrivals), max(f.t1 for f in lfpg_arrivals) + 1)
    inside = [(seconds >= f.t0) & (seconds <= f.t1) for f in lfpg_arrivals]
    assert summary["max_airborne"] == np.sum(inside, axis=0).max()
    assert summary["start"].startswith("2021-10-07 12:0") and summary["end"].startswith("2021-10-07 14:5")
    printed = capsys.readouterr().out
    assert f"{len(lfpg_arrivals)} complete arrivals" in printed and "26L" in printed and "08R" in printed
    png = tmp_path / "out" / "LFPG_arrivals.png"
    assert summary["png"] == str(png)
    image = matplotlib.image.imread(png)
    assert image.shape[0] > 400 and image.shape[1] > 800
    # Tracks coloured by runway: the picture holds many distinct colours, not a blank canvas.
    assert len(np.unique(image[..., :3].reshape(-1, 3), axis=0)) > 50
    assert not list((tmp_path / "out").glob("*.tmp*"))


def test_data_report_unknown_airport(tmp_path):
    with pytest.raises(ValueError, match="QQQQ"):
        data_report("QQQQ", None, tmp_path)
    assert not tmp_path.joinpath("QQQQ_arrivals.png").exists()


def test_cli_data_command(tmp_path, capsys):
    from irl.cli import main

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
        assert d[0] >= np.hypot(f.x[0] - end.x, f.y[0] - end.y) - 1e-6  # never shorter than straight


def test_recorded_spacing_per_flow_phase(lfpg_arrivals, lfpo_arrivals, tmp_path):
    """The four LFPG pairs under 3 NM within 1,000 ft (none at LFPO), phases as documented."""
    import json

    from atc_env.spacing import PHASES, flow_phase, recorded_spacing, spacing_report

    pairs = recorded_spacing(lfpg_arrivals, "LFPG")
    lost = sorted((p for p in pairs if p["lost_3nm"]), key=lambda p: p["closest_xy_m"])
    assert len(lost) == 4 and 3_000.0 < lost[0]["closest_xy_m"] < 4_000.0
    assert all(p["phase"] in PHASES and abs(p["dz_m"]) < 304.8 and p["closest_xy_m"] < 30_000.0 for p in pairs)
    assert not [p for p in recorded_spacing(lfpo_arrivals, "LFPO") if p["lost_3nm"]]
    # phases: 10 km before a threshold landing east, heading east is final, west downwind, north en route
    states = np.array([[-10_000.0, 0.0, 500.0, 0.0], [-10_000.0, 3_000.0, 900.0, np.pi], [-10_000.0, 0.0, 900.0, np.pi / 2],
                       [-60_000.0, 0.0, 3000.0, np.pi]])
    assert flow_phase(states, (0.0, 0.0), 0.0).tolist() == [2, 1, 0, 0]
    report = spacing_report(lfpg_arrivals, "LFPG", 5750.0, 2300.0, tmp_path)
    saved = json.loads((tmp_path / "spacing.json").read_text())
    assert saved["table"] == report["table"] and saved["table"]["all"]["under_3nm"] == 4
    assert sum(saved["table"][p]["pairs"] for p in PHASES) == saved["table"]["all"]["pairs"] == len(pairs)
    assert (tmp_path / "spacing.png").read_bytes()[:4] == b"\x89PNG"
