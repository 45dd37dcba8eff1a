"""`atc-irl train`: MaxEnt IRL on an airport's recorded arrivals, into a model folder.

The folder receives: `cost.npz` + `cost.json` (the learned cost, `irl.load_cost(DIR)`),
`split.json` (the held-out flights, never trained on), `config.json`, `train_log.csv` (one
row per iteration: margin, time-out, path difference, thresholds), `epochs.csv` (per-epoch
means), `checkpoint.npz` + `checkpoint.json` (after every epoch; `--resume` continues from
them) and `training_curves.png`.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from atc_env.airports import get_airport
from atc_env.datasets import load_arrivals
from irl.costs import atomic_write_text
from irl.maxent import MaxEntTrainer, StepRecord, TrainConfig, _json_safe
from irl.split import read_split, split_flights, write_split

CONFIG_FILE = "config.json"
LOG_FILE = "train_log.csv"
EPOCH_FILE = "epochs.csv"
CURVES_FILE = "training_curves.png"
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
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(path)


def read_log(folder: Path) -> list[dict]:
    """The per-iteration log of a model folder as dicts of floats/ints/str."""
    path = Path(folder) / LOG_FILE
    if not path.exists():
        raise FileNotFoundError(f"{path} not found")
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
    fig.savefig(path, dpi=110)
    plt.close(fig)


def train_command(
    airport: str = "LFPG",
    path: Path | None = None,
    out: Path = Path("runs/lfpg"),
    seed: int = 0,
    iterations: int | None = None,
    resume: bool = False,
    config: TrainConfig | None = None,
    quiet: bool = False,
) -> Path:
    """Train, writing everything into `out`; returns `out`.

    `iterations` sets the stage-one epochs (the config's default otherwise). With `resume`, the
    folder's config, seed and split are reused and training continues from the last checkpoint.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    config_path = out / CONFIG_FILE
    if resume and config_path.exists():
        saved = json.loads(config_path.read_text())
        if saved["airport"] != airport.upper() or int(saved["seed"]) != int(seed):
            raise ValueError(f"{config_path}: this folder was trained for {saved['airport']} with seed {saved['seed']}")
        cfg = TrainConfig.from_json(saved["train"])
        if iterations is not None and iterations != cfg.epochs:
            raise ValueError(f"--iterations {iterations} differs from the folder's {cfg.epochs}: resume keeps the config")
    else:
        cfg = config if config is not None else TrainConfig()
        if iterations is not None:
            if iterations < 1:
                raise ValueError(f"--iterations must be >= 1, got {iterations}")
            cfg = dataclasses.replace(cfg, epochs=iterations, warmup_epochs=min(cfg.warmup_epochs, iterations - 1))
    info = get_airport(airport)
    flights = load_arrivals(info.icao, path)
    if resume and (out / "split.json").exists():
        split = read_split(out, flights)
    else:
        split = split_flights(flights, cfg.heldout_fraction, seed)
        write_split(out, flights, split)
    frame = {"lat0_deg": info.frame.lat0_deg, "lon0_deg": info.frame.lon0_deg, "h0_m": info.frame.h0_m}
    settings = {
        "airport": info.icao, "data": str(path) if path is not None else None, "seed": int(seed),
        "enu_frame": frame, "train": cfg.to_json(),
    }
    atomic_write_text(config_path, json.dumps(settings, indent=2))

    log_path = out / LOG_FILE
    bar = None

    def progress(rec: StepRecord) -> None:
        with log_path.open("a", newline="") as fh:
            csv.DictWriter(fh, fieldnames=LOG_FIELDS).writerow(dataclasses.asdict(rec))
        if bar is not None:
            bar.update(1)
            bar.set_postfix(epoch=rec.epoch, stage=rec.stage, out=int(rec.timed_out), diff_km=f"{rec.min_path_diff_m / 1e3:.1f}")

    trainer = MaxEntTrainer(flights, split.train, cfg, seed=seed, checkpoint_dir=out, progress=progress)
    if resume:
        trainer.load_checkpoint()
    # The log restarts from the checkpoint's rows: iterations of an interrupted epoch are redone.
    write_csv(log_path, [dataclasses.asdict(r) for r in trainer.records], LOG_FIELDS)
    total = cfg.total_epochs * len(trainer.train)
    bar = tqdm(total=total, initial=len(trainer.records), desc=f"train {info.icao}", unit="flight", disable=quiet)
    start = time.perf_counter()
    trainer.run()
    bar.close()
    seconds = time.perf_counter() - start

    summary = epoch_summary(trainer.records)
    write_csv(out / EPOCH_FILE, summary, list(summary[0].keys()) if summary else ["epoch"])
    trainer.model.save(out, extra=_json_safe({
        **settings, "n_train": len(trainer.train), "n_heldout": len(split.heldout),
        "train_seconds_this_run": seconds, "epochs": summary,
    }))
    if trainer.records:
        plot_training_curves(trainer.records, out / CURVES_FILE)
    if not quiet:
        last = summary[-1] if summary else {}
        sep = trainer.model.separation
        print(
            f"trained on {len(trainer.train)} {info.icao} arrivals ({len(split.heldout)} held out) in {seconds:.0f} s; "
            f"last epoch: time-outs {last.get('timeout_fraction', float('nan')):.2f}, "
            f"path difference {last.get('mean_min_path_diff_m', float('nan')) / 1e3:.2f} km; "
            f"thresholds v_xy {sep.v_xy_m / 1e3:.2f} km, v_z {sep.v_z_m / 1e3:.2f} km -> {out}"
        )
    return out
