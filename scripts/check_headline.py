"""Compare a `make demo` run with the README's headline figures (docs/headline.json).

    python scripts/check_headline.py runs/lfpg            # exit 1 if a figure is out of tolerance
    python scripts/check_headline.py runs/lfpg --warn     # print the comparison, always exit 0

docs/headline.json holds each figure the README's headline table reports, where in the run it
is read from (a dotted path into MODEL/eval/metrics.json or MODEL/cost.json), its unit and the
tolerance a fresh machine is held to (docs/robustness.md, "Reproducible figures").
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HEADLINE = Path(__file__).resolve().parents[1] / "docs" / "headline.json"
SCALE = {"km": 1e-3, "count": 1.0, "epochs": 1.0}  # from the stored unit (m or a count)


def read_figure(model: Path, source: str) -> float:
    """`source` is FILE:dotted.path, FILE one of eval/metrics.json or cost.json under `model`."""
    name, _, dotted = source.partition(":")
    path = model / name
    if not path.is_file():
        raise SystemExit(f"{path} is missing: run `make demo` (train, then evaluate) first")
    value = json.loads(path.read_text())
    for part in dotted.split("."):
        try:
            value = value[int(part)] if isinstance(value, list) else value[part]
        except (KeyError, IndexError, ValueError):
            raise SystemExit(f"{path} has no {dotted!r}: was it written by this version?") from None
    return float(len(value) if isinstance(value, list) else value)


def compare(model: Path, headline: dict) -> list[tuple[str, float, float, float, bool]]:
    """(figure, README value, this run's value, tolerance, within) per headline figure."""
    rows = []
    for name, spec in headline["figures"].items():
        got = read_figure(model, spec["source"]) * SCALE[spec["unit"]]
        rows.append(
            (
                name,
                spec["value"],
                got,
                spec["tolerance"],
                abs(got - spec["value"]) <= spec["tolerance"] + 1e-9,
            )
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", type=Path, help="model folder of `make demo` (with eval/ inside)")
    parser.add_argument("--warn", action="store_true", help="report a difference, exit 0")
    args = parser.parse_args(argv)
    headline = json.loads(HEADLINE.read_text())
    rows = compare(args.model, headline)
    print(f"{'headline figure':46} {'README':>8} {'this run':>9} {'tolerance':>10}")
    for name, want, got, tol, ok in rows:
        print(f"{name:46} {want:8.2f} {got:9.2f} {tol:>10.2f} {'' if ok else ' OUT OF TOLERANCE'}")
    out = [r[0] for r in rows if not r[4]]
    if not out:
        print("every headline figure lies within the README's tolerance")
        return 0
    print(
        f"{len(out)} figure(s) outside the README's tolerance (docs/robustness.md, "
        '"Reproducible figures", says what can move them)'
    )
    return 0 if args.warn else 1


if __name__ == "__main__":
    sys.exit(main())
