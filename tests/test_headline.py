"""The README's headline figures, docs/headline.json and scripts/check_headline.py agree.

docs/headline.json is what `make demo` is compared with on a fresh machine (docs/robustness.md,
"Reproducible figures"); the README must show the same numbers, and the checker must pass a run
inside every tolerance and fail one outside any.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from repo_scripts import load_script  # tests/ is on sys.path

ROOT = Path(__file__).resolve().parents[1]
HEADLINE = json.loads((ROOT / "docs" / "headline.json").read_text())
CHECKER = load_script("scripts/check_headline.py")


def what_it_learns() -> str:
    text = (ROOT / "README.md").read_text()
    match = re.search(r"^## What it learns\n(.*?)^## ", text, re.S | re.M)
    assert match, 'README.md has no "## What it learns" section'
    return match.group(1)


@pytest.mark.parametrize("name", sorted(HEADLINE["figures"]))
def test_the_readme_shows_each_headline_figure(name):
    spec = HEADLINE["figures"][name]
    assert spec["readme"] in what_it_learns(), (
        f"README's headline lacks {spec['readme']!r} ({name})"
    )
    shown = float(re.match(r"[\d.]+", spec["readme"]).group())
    assert shown == pytest.approx(spec["value"]), (
        f"{name}: README {shown}, headline.json {spec['value']}"
    )


def fake_run(tmp_path: Path, shift: dict[str, float]) -> Path:
    """A model folder whose figures are the headline's, each moved by `shift[name]` (its unit)."""
    files: dict[str, dict] = {"eval/metrics.json": {}, "cost.json": {}}
    for name, spec in HEADLINE["figures"].items():
        file, _, dotted = spec["source"].partition(":")
        value = spec["value"] + shift.get(name, 0.0)
        stored = value * 1e3 if spec["unit"] == "km" else value
        node = files[file]
        *parents, leaf = dotted.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = [0.0] * round(stored) if spec.get("list") else stored
    for file, content in files.items():
        (tmp_path / file).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / file).write_text(json.dumps(content))
    return tmp_path


def test_a_run_inside_every_tolerance_passes(tmp_path, capsys):
    shift = {}  # 0.9 of each tolerance, alternately up and down; counts move by whole units
    for i, (name, spec) in enumerate(sorted(HEADLINE["figures"].items())):
        step = 0.9 * spec["tolerance"] * (-1) ** i
        shift[name] = step if spec["unit"] == "km" else round(step)
    assert CHECKER.main([str(fake_run(tmp_path, shift))]) == 0
    assert "within the README's tolerance" in capsys.readouterr().out


@pytest.mark.parametrize("name", sorted(HEADLINE["figures"]))
def test_a_run_outside_one_tolerance_fails(name, tmp_path, capsys):
    spec = HEADLINE["figures"][name]
    step = spec["tolerance"] + (1.0 if spec["unit"] != "km" else 0.05)
    run = fake_run(tmp_path, {name: step})
    assert CHECKER.main([str(run)]) == 1
    out = capsys.readouterr().out
    assert "OUT OF TOLERANCE" in [line for line in out.splitlines() if line.startswith(name)][0]
    assert CHECKER.main([str(run), "--warn"]) == 0


def test_a_missing_evaluation_is_named(tmp_path):
    with pytest.raises(SystemExit, match="make demo"):
        CHECKER.main([str(tmp_path)])
