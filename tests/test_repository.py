"""The repository's own files: what a merge or an edit can leave behind unnoticed."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MARKER = re.compile(r"^(<{7}|={7}|>{7})( |$)", re.MULTILINE)


def _tracked_text_files() -> list[Path]:
    try:
        out = subprocess.run(
            ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    suffixes = {".py", ".md", ".toml", ".txt", ".cfg", ".yaml", ".yml", ".ipynb", ""}
    return [
        ROOT / p for p in out.splitlines() if Path(p).suffix in suffixes and (ROOT / p).is_file()
    ]


def test_no_merge_conflict_markers():
    files = _tracked_text_files()
    assert len(files) > 20  # the listing worked
    hits = [
        f"{p.relative_to(ROOT)}:{text[: m.start()].count(chr(10)) + 1}"
        for p in files
        for text in [p.read_text(errors="replace")]
        for m in MARKER.finditer(text)
    ]
    assert not hits, f"merge-conflict markers left in {hits}"


def test_marker_pattern_finds_a_conflict():
    sample = "a\n<<<<<<< HEAD\nb\n=======\nc\n>>>>>>> branch\n"
    assert len(MARKER.findall(sample)) == 3
    assert not MARKER.findall(
        "a ======= b\n========\n"
    )  # a table rule or heading underline is no marker
