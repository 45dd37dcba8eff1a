"""`atc-irl train`: MaxEnt IRL on an airport's recorded arrivals, into a model folder.

The folder receives: `cost.npz` + `cost.json` (the learned cost, `irl.load_cost(DIR)`),
`split.json` (the held-out flights, never trained on), `config.json`, `train_log.csv` (one
row per iteration: margin, time-out, path difference, thresholds), `epochs.csv` (per-epoch
means), `checkpoint.npz` (after every epoch; `--resume` continues from it) and
`training_curves.png`; `irl.model_folder` says in which order and how they vouch for each other.
Outside the vouched files, just before the manifest: `spacing.json` + `spacing.png`, the closest
spacing recorded pairs kept, per flow phase, next to the learned thresholds (atc_env/spacing.py).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from atc_env.data.airports import get_airport
from atc_env.atomic import atomic_write, atomic_write_json, atomic_write_text
from atc_env.data.load import load_arrivals
from atc_env.errors import InputError, output_folder
from atc_env.spacing import spacing_report
from irl.costs import HASHES_FIELD
from irl.maxent import MaxEntTrainer, StepRecord, TrainConfig, _json_safe
from irl.model_folder import (
    CONFIG_FILE, CURVES_FILE, EPOCH_FILE, LOG_FILE, SCHEMA_VERSION, VOUCHED_FILES, file_sha256, present_model_files,
    read_config, remove_model,
)
from irl.parallel import Workers
from irl.split import SPLIT_FILE, read_split, split_flights, write_split
LOG_FIELDS = [f.name for f in dataclasses.fields(StepRecord)]


def epoch_summary(records: list[StepRecord]) -> list[dict]:
    """Per-epoch means of the log (time-outs over planned iterations)."""
    rows = []
    for epoch in sorted({r.epoch for r in records}):
        rs = [r for r in records if r.epoch == epoch]
        planned = [r for r in rs if r.expansions > 0]
        margins = np.array([r.margin_m for r in rs], dtype=float)
        diffs = np.array([r.min_path_diff_m for r in rs], dtype=float)
        rows.append({
            "epoch": epoch,
            "stage": rs[0].stage,
            "iterations": len(rs),
            "expert_only": sum(r.expert_only for r in rs),
            "timeout_fraction": float(np.mean([r.timed_out for r in planned])) if planned else float("nan"),
            "mean_margin_m": float(np.nanmean(margins)) if np.any(np.isfinite(margins)) else float("nan"),
            "mean_min_path_diff_m": float(np.nanmean(diffs)) if np.any(np.isfinite(diffs)) else float("nan"),
            "v_xy_m": rs[-1].v_xy_m,
            "v_z_m": rs[-1].v_z_m,
            "n_cells": rs[-1].n_cells,
            "plan_seconds": float(sum(r.plan_seconds for r in rs)),
        })
    return rows


def write_csv(path: Path, rows: list[dict], fields: list[str]) -> None:
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=fields)
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_text(path, text.getvalue())


def read_log(folder: Path) -> list[dict]:
    """The per-iteration log of a model folder as dicts of floats/ints/str."""
    path = Path(folder) / LOG_FILE
    if not path.is_file():
        raise InputError("training log not found", path)
    with path.open() as fh:
        return list(csv.DictReader(fh))


def plot_training_curves(records: list[StepRecord], path: Path) -> None:
    """Paper Fig. 4 in spirit: margin, time-outs, path difference and thresholds per epoch."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = epoch_summary(records)
    epochs = [r["epoch"] for r in rows]
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.6))
    panels = [
        ("mean_margin_m", "cost margin (learner - expert), km", 1e-3),
        ("timeout_fraction", "fraction of time-outs", 1.0),
        ("mean_min_path_diff_m", "avg. min path difference, km", 1e-3),
    ]
    for ax, (key, title, scale) in zip(axes, panels):
        ax.plot(epochs, [r[key] * scale for r in rows], "o-")
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("epoch")
    stage_two = [r["epoch"] for r in rows if r["stage"] == 2]
    for ax in axes[:3]:
        if stage_two:
            ax.axvspan(min(stage_two) - 0.5, max(stage_two) + 0.5, color="0.9", zorder=0, label="stage two (J_o)")
    it = [r.iteration for r in records]
    axes[3].plot(it, [r.v_xy_m / 1e3 for r in records], label="v_xy")
    axes[3].plot(it, [r.v_z_m / 1e3 for r in records], label="v_z")
    axes[3].set_title("separation thresholds, km", fontsize=10)
    axes[3].set_xlabel("iteration")
    axes[3].legend()
    fig.tight_layout()
    atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=110))
    plt.close(fig)


def _prepare_folder(out: Path, resume: bool, overwrite: bool) -> None:
    """A folder to train into: new, empty of model files, or (--resume) a run to continue."""
    if resume and overwrite:
        raise InputError("give --resume (continue the run in the folder) or --overwrite (replace it), not both")
    output_folder(out, "model folder")
    present = present_model_files(out)
    if present and not (resume or overwrite):
        raise InputError(
            f"already holds a model or a training run ({', '.join(present)}): pass --resume to continue it, "
            "--overwrite to replace it, or choose a new --out", out)
    if overwrite:
        remove_model(out)
    for stale in out.glob(".*.tmp"):  # temporary files of a killed write: never complete, never read
        stale.unlink(missing_ok=True)


def _data_path(path: Path | None) -> str | None:
    return None if path is None else str(Path(path).resolve())


def _resumed_settings(config_path: Path, airport: str, data: str | None, seed: int, iterations: int | None,
                      batches: dict | None = None):
    """The saved settings and config of the run to continue; refused if the request differs."""
    saved, cfg = read_config(config_path.parent)
    if saved["airport"] != airport or int(saved["seed"]) != int(seed):
        raise InputError(f"this folder was trained for {saved['airport']} with seed {saved['seed']}: "
                         "--resume keeps them", config_path)
    if saved["data"] != data:
        raise InputError(f"this folder was trained on --data {saved['data'] or '(the embedded sample)'}, not "
                         f"{data or '(the embedded sample)'}: --resume keeps the data", config_path)
    if iterations is not None and iterations != cfg.epochs:
        raise InputError(f"--iterations {iterations} differs from the folder's {cfg.epochs}: resume keeps the config",
                         config_path)
    for name, value in (batches or {}).items():
        if value != getattr(cfg, name):
            raise InputError(f"--{name.replace('_', '-')} {value} differs from the folder's {getattr(cfg, name)}: "
                             "resume keeps the config", config_path)
    return saved, cfg


def train_command(
    airport: str = "LFPG",
    path: Path | None = None,
    out: Path = Path("runs/lfpg"),
    seed: int = 0,
    iterations: int | None = None,
    resume: bool = False,
    config: TrainConfig | None = None,
    quiet: bool = False,
    overwrite: bool = False,
    batch_size: int | None = None,
    stage_two_batch_size: int | None = None,
    workers: int = 1,
    ray_address: str | None = None,
) -> Path:
    """Train, writing everything into `out`; returns `out`.

    `iterations` sets the stage-one epochs (the config's default otherwise). A folder holding
    model files is refused unless `resume` (reuse its config, seed, data and split and continue
    from the last checkpoint) or `overwrite` (remove them first). The write order is in
    `irl.model_folder`: cost.json comes last and vouches for the rest.

    `batch_size` and `stage_two_batch_size` set the config's mini-batches (`TrainConfig`); `workers` and
    `ray_address` say where plans run (`irl.parallel.Workers`), which changes no result.
    """
    out = Path(out)
    info = get_airport(airport)  # arguments first: --overwrite removes nothing for a typo
    if iterations is not None and iterations < 1:
        raise InputError(f"--iterations must be >= 1, got {iterations}")
    batches = {k: v for k, v in (("batch_size", batch_size), ("stage_two_batch_size", stage_two_batch_size)) if v is not None}
    for name, value in batches.items():
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise InputError(f"--{name.replace('_', '-')} must be a whole number >= 1, got {value!r}")
    with Workers(workers, ray_address) as pool:
        return _train(info, path, out, seed, iterations, resume, config, quiet, overwrite, batches, pool)


def _train(info, path, out, seed, iterations, resume, config, quiet, overwrite, batches: dict, pool: Workers) -> Path:
    _prepare_folder(out, resume, overwrite)
    data = _data_path(path)
    config_path = out / CONFIG_FILE
    if resume and config_path.exists():
        settings, cfg = _resumed_settings(config_path, info.icao, data, seed, iterations, batches)
    else:
        cfg = config if config is not None else TrainConfig()
        if iterations is not None:
            cfg = dataclasses.replace(cfg, epochs=iterations, warmup_epochs=min(cfg.warmup_epochs, iterations - 1))
        cfg = dataclasses.replace(cfg, **batches)
        frame = {"lat0_deg": info.frame.lat0_deg, "lon0_deg": info.frame.lon0_deg, "h0_m": info.frame.h0_m}
        settings = {
            "schema_version": SCHEMA_VERSION, "airport": info.icao, "data": data, "seed": int(seed),
            "enu_frame": frame, "train": cfg.to_json(),
        }
        atomic_write_json(config_path, settings)
    config_sha = file_sha256(config_path)
    flights = load_arrivals(info.icao, data, mapper=pool.map)  # many files: read in parallel
    if resume and (out / SPLIT_FILE).exists():
        split = read_split(out, flights, config_sha256=config_sha)
    else:
        split = split_flights(flights, cfg.heldout_fraction, seed)
        write_split(out, flights, split, config_sha)

    log_path = out / LOG_FILE
    bar = None

    def progress(rec: StepRecord) -> None:
        # Appended row by row; a kill can cut the last row, and --resume rewrites the log from the checkpoint.
        with log_path.open("a", newline="") as fh:
            csv.DictWriter(fh, fieldnames=LOG_FIELDS).writerow(dataclasses.asdict(rec))
        if bar is not None:
            bar.update(1)
            bar.set_postfix(epoch=rec.epoch, stage=rec.stage, out=int(rec.timed_out), diff_km=f"{rec.min_path_diff_m / 1e3:.1f}")

    trainer = MaxEntTrainer(flights, split.train, cfg, seed=seed, checkpoint_dir=out, progress=progress, workers=pool)
    if resume:
        trainer.load_checkpoint()
    # The log restarts from the checkpoint's rows: iterations of an interrupted epoch are redone.
    write_csv(log_path, [dataclasses.asdict(r) for r in trainer.records], LOG_FIELDS)
    total = cfg.total_epochs * len(trainer.train)
    bar = tqdm(total=total, initial=len(trainer.records), desc=f"train {info.icao}", unit="flight", disable=quiet)
    start = time.perf_counter()
    trainer.run()
    bar.total = bar.n  # stage two may stop before its cap (thresholds settled)
    bar.refresh()
    bar.close()
    seconds = time.perf_counter() - start

    summary = epoch_summary(trainer.records)
    write_csv(out / EPOCH_FILE, summary, list(summary[0].keys()) if summary else ["epoch"])
    if trainer.records:
        plot_training_curves(trainer.records, out / CURVES_FILE)
    # Next to the learned thresholds, the spacing the recorded controllers kept (atc_env/spacing.py);
    # before the manifest, which is written last.
    sep = trainer.model.separation
    spacing = spacing_report(flights, info.icao, sep.v_xy_m, sep.v_z_m, out)
    described = {k: v for k, v in settings.items() if k != "schema_version"}
    trainer.model.save(out, extra=_json_safe({  # last: cost.json is the manifest of the finished model
        **described, "n_train": len(trainer.train), "n_heldout": len(split.heldout),
        "train_seconds_this_run": seconds, "epochs": summary,
        "stage_two": {"relative_changes": trainer.stage_two_changes(), "converged": trainer.stage_two_converged(),
                      "tolerance": cfg.stage_two_tolerance, "cap": cfg.stage_two_epochs},
        HASHES_FIELD: {name: file_sha256(out / name) for name in VOUCHED_FILES},
    }))
    if not quiet:
        last = summary[-1] if summary else {}
        print(
            f"trained on {len(trainer.train)} {info.icao} arrivals ({len(split.heldout)} held out) in {seconds:.0f} s; "
            f"last epoch: time-outs {last.get('timeout_fraction', float('nan')):.2f}, "
            f"path difference {last.get('mean_min_path_diff_m', float('nan')) / 1e3:.2f} km; "
            f"thresholds v_xy {sep.v_xy_m / 1e3:.2f} km, v_z {sep.v_z_m / 1e3:.2f} km "
            f"({'converged' if trainer.stage_two_converged() else 'not converged'} after "
            f"{len(trainer.stage_two_changes())} stage-two epochs) -> {out}"
        )
        every = spacing["table"]["all"]
        if every["pairs"]:
            print(f"recorded pairs within 1,000 ft: {every['pairs']}, closest spacing median {every['median_km']:.1f} km, "
                  f"{every['inside_learned_v_xy']:.0%} inside v_xy (spacing.json, spacing.png)")
    return out
