"""README.md stays a user's page: short, no history, and its Python quickstart runs as written.

The quickstart is the one ```python block under the heading "Python quickstart". It names a
model folder as the literal "runs/lfpg" (what `make demo` writes); the test trains a small real
model (expert-only epochs, no planning: seconds) and runs the block against it, in a fresh
namespace, exactly as a user would paste it.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from irl.commands.options import TrainCommand
from irl.commands.train import run as train
from irl.config import TrainConfig

README = Path(__file__).resolve().parents[1] / "README.md"
MODEL_LITERAL = '"runs/lfpg"'
MAX_LINES = 300

# Expert-only epochs on three training flights: a real model folder without planning.
QUICK = TrainConfig(epochs=2, warmup_epochs=2, stage_two_epochs=0, max_train_flights=3)


def quickstart(text: str) -> str:
    """The single ```python block of the README's "Python quickstart" section."""
    section = re.search(r"^## Python quickstart\n(.*?)(?=^## |\Z)", text, re.MULTILINE | re.DOTALL)
    assert section, 'README.md has no "## Python quickstart" section'
    blocks = re.findall(r"^```python\n(.*?)^```", section.group(1), re.MULTILINE | re.DOTALL)
    assert len(blocks) == 1, (
        f"expected exactly one ```python block under Python quickstart, found {len(blocks)}"
    )
    return blocks[0]


def test_readme_is_short_and_has_no_history():
    lines = README.read_text().splitlines()
    assert len(lines) <= MAX_LINES, (
        f"README.md has {len(lines)} lines (at most {MAX_LINES}); details go to docs/"
    )
    history = [
        f"{i}: {line}"
        for i, line in enumerate(lines, 1)
        if re.search(r"previous version|this version", line, re.IGNORECASE)
    ]
    assert not history, f"history belongs in CHANGELOG.md: {history}"


def test_quickstart_block_is_found():
    code = quickstart(README.read_text())
    assert code.count(MODEL_LITERAL) == 1, (
        f"the quickstart names its model folder once, as {MODEL_LITERAL}"
    )
    assert "irl.load_cost(MODEL)" in code


@pytest.fixture(scope="module")
def small_model(tmp_path_factory):
    out = tmp_path_factory.mktemp("readme") / "model"
    train(TrainCommand(out=out, train=QUICK), quiet=True)
    return out


def test_python_quickstart_runs(small_model):
    code = quickstart(README.read_text()).replace(MODEL_LITERAL, repr(str(small_model)))
    namespace: dict = {"__name__": "__readme__"}
    exec(compile(code, f"{README}:Python quickstart", "exec"), namespace)
    # What the block promises in its comments.
    assert len(namespace["flights"]) == 48
    assert namespace["traffic"].states.shape[0] == 48
    assert not namespace["shortest"].timed_out and not namespace["learned"].timed_out
    assert namespace["learned"].epsilon >= 1.0
    assert len(namespace["rewards"]) == 3  # the three agents of the parallel env
