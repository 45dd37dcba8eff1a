"""The training log and the checkpoint: `StepRecord` (one iteration, a row of train_log.csv),
`epoch_summary` (epochs.csv) and checkpoint.npz, written after every epoch and read back,
validated, by `--resume`.

A checkpoint is one file, replaced atomically: the parameters (`LearnedCost.state_arrays`) and a
JSON 'meta' entry with progress, log, seed and config, so a kill leaves the previous checkpoint
or the new one, never a mix.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from atc_env.atomic import atomic_savez, json_safe
from atc_env.errors import (
    InputError,
    dataclass_from_json,
    read_npz,
    require_mapping,
    require_number,
)
from irl.config import TrainConfig

CHECKPOINT_FILE = (
    "checkpoint.npz"  # parameters plus a JSON 'meta' entry: one file, one atomic write
)
LEGACY_CHECKPOINT_META = (
    "checkpoint.json"  # the second file of checkpoints before CHECKPOINT_VERSION 1
)
CHECKPOINT_VERSION = 1


@dataclass
class StepRecord:
    """One training iteration (one flight), a row of the CSV log."""

    epoch: int
    stage: int
    iteration: int
    flight: int  # index in the flight list
    icao24: str
    timed_out: bool
    expert_only: bool
    margin_m: float  # learner minus expert cost under J_a (nan on time-out)
    min_path_diff_m: float  # straight line for a time-out
    expert_cost: float  # loss terms, sample units
    learner_cost: float
    v_xy_m: float
    v_z_m: float
    n_cells: int
    expansions: int
    plan_seconds: float


_RECORD_FIELDS = {f.name: str(f.type) for f in fields(StepRecord)}
LOG_FIELDS = [f.name for f in dataclasses.fields(StepRecord)]  # the columns of train_log.csv


def epoch_summary(records: list[StepRecord]) -> list[dict]:
    """Per-epoch means of the log (time-outs over planned iterations)."""
    rows = []
    for epoch in sorted({r.epoch for r in records}):
        rs = [r for r in records if r.epoch == epoch]
        planned = [r for r in rs if r.expansions > 0]
        margins = np.array([r.margin_m for r in rs], dtype=float)
        diffs = np.array([r.min_path_diff_m for r in rs], dtype=float)
        rows.append(
            {
                "epoch": epoch,
                "stage": rs[0].stage,
                "iterations": len(rs),
                "expert_only": sum(r.expert_only for r in rs),
                "timeout_fraction": float(np.mean([r.timed_out for r in planned]))
                if planned
                else float("nan"),
                "mean_margin_m": float(np.nanmean(margins))
                if np.any(np.isfinite(margins))
                else float("nan"),
                "mean_min_path_diff_m": float(np.nanmean(diffs))
                if np.any(np.isfinite(diffs))
                else float("nan"),
                "v_xy_m": rs[-1].v_xy_m,
                "v_z_m": rs[-1].v_z_m,
                "n_cells": rs[-1].n_cells,
                "plan_seconds": float(sum(r.plan_seconds for r in rs)),
            }
        )
    return rows


def save_checkpoint(
    folder: Path,
    arrays: dict[str, np.ndarray],
    epochs_done: int,
    seed: int,
    config: TrainConfig,
    train: list[int],
    records: list[StepRecord],
) -> None:
    """One file, replaced atomically after every epoch: parameters and the JSON of progress,
    log, seed and config together, so a kill leaves the previous checkpoint or this one."""
    folder.mkdir(parents=True, exist_ok=True)
    meta = {
        "checkpoint_version": CHECKPOINT_VERSION,
        "epochs_done": epochs_done,
        "seed": seed,
        "config": config.to_json(),
        "train": [int(i) for i in train],
        "records": [asdict(r) for r in records],
    }
    arrays = {**arrays, "meta": np.array(json.dumps(json_safe(meta), allow_nan=False))}
    atomic_savez(folder / CHECKPOINT_FILE, arrays)


def load_checkpoint(
    folder: Path, seed: int, config: TrainConfig, train: list[int]
) -> tuple[dict[str, np.ndarray], list[StepRecord], int] | None:
    """The checkpoint of a run with this seed, config and training flights -> (parameter arrays,
    log, epochs done), or None when there is none.

    Everything read is validated; a corrupt, foreign or mismatched checkpoint raises InputError
    (the arrays are validated when the model loads them, `LearnedCost.load_arrays`).
    """
    path = folder / CHECKPOINT_FILE
    if (folder / LEGACY_CHECKPOINT_META).exists():
        raise InputError(
            f"{LEGACY_CHECKPOINT_META} was written by an older atc-irl (two-file checkpoints); "
            "start a new --out folder or pass --overwrite",
            folder,
        )
    if not path.exists():
        return None
    arrays = read_npz(path, "checkpoint")
    meta = checkpoint_meta(arrays.pop("meta", None), path)
    saved = dataclass_from_json(TrainConfig, meta["config"], path, "config")
    if meta["seed"] != seed or saved != config:
        raise InputError("was written with another seed or config: start a new --out folder", path)
    if meta["train"] != [int(i) for i in train]:
        raise InputError("was written for other training flights", path)
    if not 0 <= meta["epochs_done"] <= config.total_epochs:  # a converged run stops earlier
        raise InputError(
            f"epochs_done {meta['epochs_done']} is outside 0..{config.total_epochs}", path
        )
    if len(meta["records"]) != meta["epochs_done"] * len(train):
        raise InputError(
            f"holds {len(meta['records'])} log rows for {meta['epochs_done']} epochs of "
            f"{len(train)} flights",
            path,
        )
    records = [step_record(r, path) for r in meta["records"]]
    return arrays, records, int(meta["epochs_done"])


def checkpoint_meta(raw: np.ndarray | None, path: Path) -> dict:
    """The checkpoint's JSON 'meta' entry, validated."""
    if raw is None or raw.dtype.kind != "U" or raw.ndim != 0:
        raise InputError("has no JSON 'meta' entry (not a checkpoint of this atc-irl)", path)
    try:
        meta = json.loads(str(raw))
    except (json.JSONDecodeError, RecursionError) as err:
        raise InputError(f"its 'meta' entry is not valid JSON ({err})", path) from err
    meta = require_mapping(meta, path, "checkpoint meta")
    if meta.get("checkpoint_version") != CHECKPOINT_VERSION:
        raise InputError(
            f"checkpoint_version {meta.get('checkpoint_version')!r}, this atc-irl reads "
            f"{CHECKPOINT_VERSION}",
            path,
        )
    for key in ("epochs_done", "seed"):
        require_number(meta, key, path, integer=True)
    train = meta.get("train")
    if not (
        isinstance(train, list)
        and all(isinstance(i, int) and not isinstance(i, bool) for i in train)
    ):
        raise InputError("'train' must be a list of flight indices", path)
    if not isinstance(meta.get("records"), list):
        raise InputError("'records' must be a list", path)
    return meta


def step_record(row, path: Path) -> StepRecord:
    """A logged iteration from JSON, validated; NaN was stored as null (strict JSON)."""
    row = require_mapping(row, path, "a log record")
    probe = {
        k: (0.0 if v is None and _RECORD_FIELDS.get(k) == "float" else v) for k, v in row.items()
    }
    dataclass_from_json(StepRecord, probe, path, "records[]")
    return StepRecord(**{k: (float("nan") if v is None else v) for k, v in row.items()})
