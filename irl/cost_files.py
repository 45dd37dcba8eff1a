"""The learned cost's files in a model folder: cost.npz (cell keys, weights, thresholds:
`LearnedCost.state_arrays`) and cost.json (grid, frame, thresholds, config), both open formats.
`save_cost` writes them, `load_metadata` reads and validates cost.json, `load_learned_cost`
gives the torch cost back, and `load_cost` and `trained_planner` what the planner reads.

cost.json is the folder's manifest, written last (irl/model_folder.py: the folder's files and
their write order): it names the SHA-256 of the cost.npz it belongs with and of the other files
it vouches for (`HASHES_FIELD`), and the SHA-256 of its own canonical content (`CONTENT_FIELD`:
every other field, so an edit of a field that changes the cost or the search is refused).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from atc_env.atomic import atomic_savez, atomic_write_json
from atc_env.costs import Cost
from atc_env.errors import (
    InputError,
    dataclass_from_json,
    read_json,
    read_npz,
    require_mapping,
    require_number,
)
from atc_env.routing import CoarseLevel
from irl.config import TrainConfig
from irl.costs import LearnedCost, RoutingCost, SeparationCost
from planners import PlannerConfig

COST_WEIGHTS_FILE = "cost.npz"
COST_META_FILE = "cost.json"
# of cost.json; 2: it names the SHA-256 of cost.npz and of the files it belongs with; 3: and of
# its own content
FORMAT_VERSION = 3
# cost.json: {file name: SHA-256 of its bytes}, the files this cost belongs with
HASHES_FIELD = "sha256"
# cost.json: SHA-256 of its canonical content, every field but this one
CONTENT_FIELD = "content_sha256"
# What an older cost.json lacks, and how to get a trusted folder from it (docs/robustness.md).
OLD_FORMATS = {
    1: (
        "was written by an older atc-irl without content hashes; retrain the model "
        "(`atc-irl train --overwrite`)"
    ),
    2: (
        "was written by an older atc-irl without a hash of its own content, so an edit of a field "
        "that changes the cost or the search would pass unnoticed; `atc-irl train --resume` (with "
        "the run's --out, --airport, --seed and --data) writes it again from the checkpoint "
        "without training, or retrain (--overwrite)"
    ),
}
NOT_A_MODEL_HINT = "is this a folder written (to the end) by `atc-irl train`?"


def cost_metadata(model: LearnedCost) -> dict[str, Any]:
    """cost.json's description of a learned cost: grid, default weight, thresholds (the format
    above)."""
    r, s = model.routing, model.separation
    return {
        "format_version": FORMAT_VERSION,
        "routing": {
            "grid_resolution": list(r.grid.resolution),  # m, m, m, rad
            # cell = floor((s - origin) / resolution), ENU of the airport
            "grid_origin": [0.0, 0.0, 0.0, 0.0],
            "default_weight": r.default,  # of an unseen base cell
            # each coarse level (atc_env/routing.py): base cells per cell along x, y, z, bearing,
            # and its default
            "coarse_levels": [
                {"factor": list(level.factor), "default_weight": level.default}
                for level in r.coarse
            ],
            "n_cells": len(r),
        },
        "separation": {
            "v_xy_m": s.v_xy_m,
            "v_z_m": s.v_z_m,
            "v_xy_cells": float(s.v_xy.detach()),
            "v_z_cells": float(s.v_z.detach()),
            "u": s.u,
            "unit_xy_m": s.unit_xy,
            "unit_z_m": s.unit_z,
        },
    }


def content_sha256(meta: dict) -> str:
    """The SHA-256 of cost.json's canonical content: every field but `CONTENT_FIELD`, as JSON,
    keys sorted, no spaces."""
    body = {k: v for k, v in meta.items() if k != CONTENT_FIELD}
    return hashlib.sha256(
        json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()
    ).hexdigest()


def save_cost(model: LearnedCost, folder: str | Path, extra: dict[str, Any] | None = None) -> Path:
    """Write a learned cost as cost.npz, then cost.json (each atomically); `extra` goes into the
    JSON (airport, ENU frame, training config, and `sha256`: the content hashes of other files it
    vouches for).

    cost.json is written last and names the SHA-256 of the cost.npz it belongs to (of the bytes
    written), so a kill between the two writes leaves a pair `load_cost` refuses instead of one it
    mixes; it also names the SHA-256 of its own content (`content_sha256`), so none of its fields
    can be edited unnoticed.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    data = atomic_savez(folder / COST_WEIGHTS_FILE, model.state_arrays())
    meta = cost_metadata(model)
    extra = dict(extra or {})
    hashes = {**extra.pop(HASHES_FIELD, {}), COST_WEIGHTS_FILE: hashlib.sha256(data).hexdigest()}
    meta.update(extra)
    meta[HASHES_FIELD] = hashes
    meta = json.loads(json.dumps(meta, allow_nan=False))  # as a reader parses it: tuples as lists
    meta[CONTENT_FIELD] = content_sha256(meta)
    atomic_write_json(folder / COST_META_FILE, meta)
    return folder


def load_learned_cost(folder: str | Path) -> LearnedCost:
    """The saved learned cost (torch), every field and array validated; InputError naming the file
    otherwise."""
    return _learned_cost(Path(folder), load_metadata(folder))


def _learned_cost(folder: Path, meta: dict[str, Any]) -> LearnedCost:
    """The learned cost of `folder` whose validated cost.json is `meta` (read once)."""
    npz_path, json_path = folder / COST_WEIGHTS_FILE, folder / COST_META_FILE
    r, s = meta["routing"], meta["separation"]
    model = LearnedCost(
        RoutingCost(
            resolution=tuple(r["grid_resolution"]),
            default=r["default_weight"],
            coarse=_coarse_levels(r, json_path),
        ),
        SeparationCost(
            v_xy_m=s["v_xy_m"],
            v_z_m=s["v_z_m"],
            u=s["u"],
            unit_xy=s["unit_xy_m"],
            unit_z=s["unit_z_m"],
        ),
    )
    if not npz_path.is_file():
        raise InputError(
            f"{COST_WEIGHTS_FILE} not found next to {json_path.name}: {NOT_A_MODEL_HINT}", folder
        )
    data = npz_path.read_bytes()
    if hashlib.sha256(data).hexdigest() != meta[HASHES_FIELD][COST_WEIGHTS_FILE]:
        raise InputError(
            f"content differs from the one {COST_META_FILE} was saved with (SHA-256): the pair was "
            "interrupted mid-write or edited; `atc-irl train --resume` rewrites both",
            npz_path,
        )
    arrays = read_npz(npz_path, "cost weights")
    model.load_arrays(arrays, npz_path)
    if len(model.routing) != r["n_cells"]:
        raise InputError(
            f"holds {len(model.routing)} cells, {COST_META_FILE} says {r['n_cells']}", npz_path
        )
    return model


def _coarse_levels(routing: dict, path: Path) -> tuple[CoarseLevel, ...]:
    """routing.coarse_levels of cost.json as CoarseLevels (absent in models saved before levels:
    none)."""
    levels = routing.get("coarse_levels", [])
    if not isinstance(levels, list):
        raise InputError(f"routing.coarse_levels must be a list, found {levels!r}", path)
    out = []
    for i, level in enumerate(levels):
        where = f"routing.coarse_levels[{i}]"
        level = require_mapping(level, path, where)
        factor = level.get("factor")
        if not (
            isinstance(factor, list)
            and len(factor) == 4
            and all(isinstance(f, int) and not isinstance(f, bool) and f >= 1 for f in factor)
        ):
            raise InputError(
                f"{where}.factor must be four whole numbers >= 1, found {factor!r}", path
            )
        require_number(level, "default_weight", path, minimum=0, where=f"{where}.")
        out.append(CoarseLevel(tuple(factor), float(level["default_weight"])))
    return tuple(out)


def _validate_metadata(meta: Any, path: Path) -> dict[str, Any]:
    meta = require_mapping(meta, path, "cost.json")
    version = meta.get("format_version")
    if version != FORMAT_VERSION:
        if isinstance(version, int) and not isinstance(version, bool) and version in OLD_FORMATS:
            raise InputError(f"format_version {version} {OLD_FORMATS[version]}", path)
        raise InputError(
            f"unsupported format_version {version!r} (this atc-irl reads {FORMAT_VERSION})", path
        )
    stamp = meta.get(CONTENT_FIELD)
    if not _is_digest(stamp):
        raise InputError(
            f"field {CONTENT_FIELD!r} must be a SHA-256 hex digest, found {stamp!r}", path
        )
    try:
        same = content_sha256(meta) == stamp
    except (ValueError, RecursionError):  # nothing a reader of ours wrote
        same = False
    if not same:
        raise InputError(
            f"content differs from the SHA-256 it was saved with ({CONTENT_FIELD}): cost.json was "
            "edited or mixes two saves, and its fields decide the cost and the search; "
            "`atc-irl train --resume` writes it again from the folder's checkpoint, or retrain "
            "(--overwrite)",
            path,
        )
    if not isinstance(meta.get("airport", ""), str):
        raise InputError(f"field 'airport' must be an ICAO code, found {meta['airport']!r}", path)
    routing = require_mapping(meta.get("routing"), path, "field 'routing'")
    resolution = routing.get("grid_resolution")
    if not (isinstance(resolution, list) and len(resolution) == 4):
        raise InputError(
            "routing.grid_resolution must be a list of 4 numbers (m, m, m, rad), "
            f"found {resolution!r}",
            path,
        )
    for i, value in enumerate(resolution):
        name = f"routing.grid_resolution[{i}]"
        require_number({name: value}, name, path, positive=True)
    require_number(routing, "default_weight", path, minimum=0, where="routing.")
    require_number(routing, "n_cells", path, minimum=0, integer=True, where="routing.")
    _coarse_levels(routing, path)
    separation = require_mapping(meta.get("separation"), path, "field 'separation'")
    for key in ("v_xy_m", "v_z_m", "u"):
        require_number(separation, key, path, minimum=0, where="separation.")
    for key in ("unit_xy_m", "unit_z_m"):
        require_number(separation, key, path, positive=True, where="separation.")
    hashes = require_mapping(meta.get(HASHES_FIELD), path, f"field {HASHES_FIELD!r}")
    for name, digest in hashes.items():
        if not _is_digest(digest):
            raise InputError(
                f"{HASHES_FIELD}.{name} must be a SHA-256 hex digest, found {digest!r}", path
            )
    if COST_WEIGHTS_FILE not in hashes:
        raise InputError(f"{HASHES_FIELD} does not name {COST_WEIGHTS_FILE}", path)
    if "train" in meta:  # the training config rides along: `trained_planner` replans with it
        dataclass_from_json(TrainConfig, meta["train"], path, "train")
    return meta


def _is_digest(value: Any) -> bool:
    return (
        isinstance(value, str) and len(value) == 64 and all(c in "0123456789abcdef" for c in value)
    )


def load_metadata(folder: str | Path) -> dict[str, Any]:
    """The JSON side of a saved model (grid, thresholds, airport, frame, config), validated."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(
            f"model folder not found: {NOT_A_MODEL_HINT}"
            if not folder.exists()
            else "is a file, expected a model folder written by `atc-irl train`",
            folder,
        )
    path = folder / COST_META_FILE
    if not path.exists():
        raise InputError(
            f"{COST_META_FILE} not found: {NOT_A_MODEL_HINT} (an unfinished training run "
            "continues with `atc-irl train --resume`)",
            folder,
        )
    return _validate_metadata(read_json(path, COST_META_FILE), path)


def trained_planner(folder: str | Path) -> PlannerConfig:
    """The `planners.search.config.PlannerConfig` a model was trained with (budgets included)."""
    return _planner_from_metadata(load_metadata(folder), Path(folder) / COST_META_FILE)


def _planner_from_metadata(meta: dict, path: Path) -> PlannerConfig:
    return dataclass_from_json(
        TrainConfig, require_mapping(meta, path, "cost.json").get("train"), path, "train"
    ).planner


def load_cost(
    folder: str | Path, airport: Any = None, *, allow_other_airport: bool = False
) -> Cost:
    """The planner-ready cost of a trained model: `planners.plan(start, goal, load_cost(DIR))`.

    J_a as a `RoutingGrid`; the learned separation thresholds ride along as `SeparationCylinders`
    with no other aircraft yet (K = 0): put other aircraft in with `with_traffic`. The cost
    carries the airport it was trained at (`Cost.airport`); with `airport` (an ICAO code or an
    `Airport`) a model of another airport is an InputError naming both, unless
    `allow_other_airport`. A cost saved without an airport (`save_cost` without one) is bound to
    none.
    """
    folder = Path(folder)
    meta = load_metadata(folder)
    trained_at = meta.get("airport")
    wanted = getattr(airport, "icao", airport)
    if (
        wanted is not None
        and trained_at is not None
        and not allow_other_airport
        and str(wanted).strip().upper() != trained_at.strip().upper()
    ):
        raise InputError(
            f"this model was trained at {trained_at}, not at {str(wanted).strip().upper()}: its "
            f"routing cost lies in {trained_at}'s frame (cost.json's airport and enu_frame); use a "
            f"model trained at {str(wanted).strip().upper()}, or ask for it explicitly "
            "(`--any-airport`, `load_cost(..., allow_other_airport=True)`)",
            folder,
        )
    model = _learned_cost(folder, meta)
    cost = model.snapshot()
    # The learned cost is shaped by the planner that trained it: it plans the same way.
    settings = (
        _planner_from_metadata(meta, folder / COST_META_FILE).search_settings()
        if "train" in meta
        else None
    )
    return Cost(
        routing=cost.routing,
        separation=model.separation.snapshot(np.zeros(1), np.zeros((0, 1, 3))),
        planner_settings=settings,
        airport=trained_at,
    )
