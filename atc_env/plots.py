"""The one way the project draws a PNG: matplotlib on its file-only backend, written atomically.

Every figure a command or benchmark saves (irl/figures.py, irl/crossval.py, irl/commands/,
benchmarks/, examples/) goes through `pyplot()` and `save_png`, so none of them needs a display
and a killed run never leaves half a PNG (atc_env/atomic.py).
"""

from __future__ import annotations

from pathlib import Path

from atc_env.atomic import atomic_write

DPI = 110  # dots per inch of every saved figure


def pyplot():
    """`matplotlib.pyplot` on the Agg backend (no display needed; imported on first use, so the
    env and the planner never import matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_png(fig, path: str | Path, dpi: int = DPI) -> None:
    """Write `fig` to `path` as PNG (atomically) and close it."""
    atomic_write(Path(path), lambda fh: fig.savefig(fh, format="png", dpi=dpi))
    pyplot().close(fig)
