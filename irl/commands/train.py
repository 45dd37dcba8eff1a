"""`atc-irl train`: MaxEnt IRL on an airport's recorded arrivals, into a model folder.

The folder receives: `cost.npz` + `cost.json` (the learned cost, `irl.load_cost(DIR)`),
`split.json` (the held-out flights, never trained on), `config.json`, `train_log.csv` (one
row per iteration: margin, time-out, path difference, thresholds), `epochs.csv` (per-epoch
means), `checkpoint.npz` (after every epoch; `--resume` continues from it) and
`training_curves.png`; `irl.model_folder` says in which order and how they vouch for each other.
Outside the vouched files, just before the manifest: `spacing.json` + `spacing.png`, the closest
spacing recorded pairs kept, per flow phase, next to the learned thresholds
(irl/commands/spacing.py).

`--resume` keeps the folder's airport, data, seed, data options and training config: a run
that asks for another airport, data or seed, or sets a training or data option (a flag or
`--config`) to a value other than the folder's, is refused and told so.

A training holds the folder's lock (irl/folder_lock.py) from before it touches anything in the
folder to its end: a second training into it (`--resume`, `--overwrite`) is refused at once,
naming the holder. Nothing in the folder changes until the run has really started (the data
loaded, the split drawn): a training that fails before (bad `--data`, an airport without
arrivals, too few arrivals for a held-out split) leaves nothing behind that blocks the corrected
command, and `--overwrite` removes the old model only then.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import time
from pathlib import Path

from tqdm import tqdm

from atc_env.atomic import atomic_write_bytes, json_bytes, json_safe
from atc_env.data.airports import Airport, get_airport
from atc_env.data.cleaning import ArrivalOptions
from atc_env.data.load import load_arrivals
from atc_env.errors import InputError, output_folder
from irl.checkpoint import LOG_FIELDS, StepRecord, epoch_summary
from irl.commands.options import TrainCommand
from irl.commands.spacing import spacing_report, summary_line
from irl.config import TrainConfig
from irl.figures import training_curves
from irl.folder_lock import FolderLock
from irl.maxent import MaxEntTrainer
from irl.model_folder import (
    CONFIG_FILE,
    CURVES_FILE,
    EPOCH_FILE,
    HASHES_FIELD,
    LOG_FILE,
    SCHEMA_VERSION,
    VOUCHED_FILES,
    present_model_files,
    read_config_sha256,
    read_data_options,
    remove_model,
    save_cost,
    write_csv,
)
from irl.parallel import Workers
from irl.split import (
    SPLIT_FILE,
    Split,
    read_split_sha256,
    require_heldout_split,
    split_flights,
    write_split,
)


def run(command: TrainCommand, quiet: bool = False) -> Path:
    """Train, writing everything into `command.out`; returns it.

    A folder holding model files is refused unless `resume` (reuse its config, seed, data and
    split and continue from the last checkpoint) or `overwrite` (remove them first). The write
    order is in `irl.model_folder`: cost.json comes last and vouches for the rest. `workers`
    and `ray_address` say where plans run (`irl.parallel.Workers`), which changes no result.
    `quiet`: no progress bar and no summary.
    """
    airport = get_airport(
        command.airport
    )  # arguments first: --overwrite removes nothing for a typo
    # the worker settings checked first too (Ray starts on first use, in the locked folder)
    with Workers(command.workers, command.ray_address) as pool, claim_folder(command):
        return train_locked(airport, command, pool, quiet)


def train(
    airport: Airport,
    command: TrainCommand,
    pool: Workers,
    quiet: bool = False,
    split: Split | None = None,
) -> Path:
    """`run` with the airport resolved and the workers started. `split`: the held-out flights to
    use instead of drawing them (cross-validation's folds, irl/crossval.py)."""
    with claim_folder(command):
        return train_locked(airport, command, pool, quiet, split)


def claim_folder(command: TrainCommand) -> FolderLock:
    """The arguments checked, then `command.out` created: -> its lock, which the training holds
    (`with`) from before anything in the folder is touched (FolderLocked names another holder)."""
    if command.resume and command.overwrite:
        raise InputError(
            "give --resume (continue the run in the folder) or --overwrite (replace it), not both"
        )
    seed = command.seed
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"--seed must be a whole number >= 0, got {seed!r}")
    return FolderLock(output_folder(Path(command.out), "model folder"))


def train_locked(
    airport: Airport,
    command: TrainCommand,
    pool: Workers,
    quiet: bool = False,
    split: Split | None = None,
) -> Path:
    """`train` in a folder this process holds the lock of (`claim_folder`)."""
    out = Path(command.out)
    prepare_folder(out, command.resume, command.overwrite)
    data = _data_path(command.data)
    config_path = out / CONFIG_FILE
    config_bytes = None  # a new run's config.json, written once the run has started
    if command.resume and config_path.exists():
        settings, cfg, options, config_sha = resumed_settings(config_path, airport, data, command)
    else:
        cfg, options = command.train, command.data_options
        frame = {
            "lat0_deg": airport.frame.lat0_deg,
            "lon0_deg": airport.frame.lon0_deg,
            "h0_m": airport.frame.h0_m,
        }
        settings = {
            "schema_version": SCHEMA_VERSION,
            "airport": airport.icao,
            "data": data,
            "seed": int(command.seed),
            "enu_frame": frame,
            "data_options": dataclasses.asdict(options),
            "train": cfg.to_json(),
        }
        config_bytes = json_bytes(settings)
        config_sha = hashlib.sha256(config_bytes).hexdigest()
    seed = int(settings["seed"])
    flights = load_arrivals(
        airport, data, mapper=pool.map, **dataclasses.asdict(options)
    )  # many files: read in parallel
    drawn = not (command.resume and (out / SPLIT_FILE).exists())
    if not drawn:
        split, split_sha = read_split_sha256(out, flights, config_sha256=config_sha)
    elif split is None:
        require_heldout_split(flights, airport.icao)
        split = split_flights(flights, cfg.heldout_fraction, seed)
    # The run has started (data loaded, split drawn): only now does the folder change.
    if command.overwrite:
        remove_model(
            out
        )  # the manifest first: from here on the folder is visibly no finished model
    if config_bytes is not None:
        atomic_write_bytes(config_path, config_bytes)
    if drawn:
        split_sha = write_split(out, flights, split, config_sha)
    vouched = {
        CONFIG_FILE: config_sha,
        SPLIT_FILE: split_sha,
    }  # of the bytes this run wrote or read, as it did

    log_path = out / LOG_FILE
    bar = None

    def progress(rec: StepRecord) -> None:
        # Appended row by row; a kill can cut the last row, and --resume rewrites the log from the
        # checkpoint.
        with log_path.open("a", newline="") as fh:
            csv.DictWriter(fh, fieldnames=LOG_FIELDS).writerow(dataclasses.asdict(rec))
        if bar is not None:
            bar.update(1)
            bar.set_postfix(
                epoch=rec.epoch,
                stage=rec.stage,
                out=int(rec.timed_out),
                diff_km=f"{rec.min_path_diff_m / 1e3:.1f}",
            )

    trainer = MaxEntTrainer(
        flights, split.train, cfg, seed=seed, checkpoint_dir=out, progress=progress, workers=pool
    )
    if command.resume:
        trainer.load_checkpoint()
    # The log restarts from the checkpoint's rows: iterations of an interrupted epoch are redone.
    write_csv(log_path, [dataclasses.asdict(r) for r in trainer.records], LOG_FIELDS)
    total = cfg.total_epochs * len(trainer.train)
    bar = tqdm(
        total=total,
        initial=len(trainer.records),
        desc=f"train {airport.icao}",
        unit="flight",
        disable=quiet,
    )
    start = time.perf_counter()
    trainer.run()
    bar.total = bar.n  # stage two may stop before its cap (thresholds settled)
    bar.refresh()
    bar.close()
    seconds = time.perf_counter() - start

    summary = epoch_summary(trainer.records)
    write_csv(out / EPOCH_FILE, summary, list(summary[0].keys()) if summary else ["epoch"])
    if trainer.records:
        training_curves(trainer.records, out / CURVES_FILE)
    # Next to the learned thresholds, the spacing the recorded controllers kept
    # (atc_env/spacing.py); before the manifest, which is written last.
    sep = trainer.model.separation
    spacing = spacing_report(flights, airport, sep.v_xy_m, sep.v_z_m, out)
    described = {k: v for k, v in settings.items() if k != "schema_version"}
    save_cost(
        trainer.model,
        out,
        extra=json_safe(
            {  # last: cost.json is the manifest of the finished model
                **described,
                "n_train": len(trainer.train),
                "n_heldout": len(split.heldout),
                "train_seconds_this_run": seconds,
                "epochs": summary,
                "stage_two": {
                    "relative_changes": trainer.stage_two_changes(),
                    "converged": trainer.stage_two_converged(),
                    "tolerance": cfg.stage_two_tolerance,
                    "cap": cfg.stage_two_epochs,
                },
                HASHES_FIELD: {name: vouched[name] for name in VOUCHED_FILES},
            }
        ),
    )
    if not quiet:
        last = summary[-1] if summary else {}
        print(
            f"trained on {len(trainer.train)} {airport.icao} arrivals "
            f"({len(split.heldout)} held out) in {seconds:.0f} s; "
            f"last epoch: time-outs {last.get('timeout_fraction', float('nan')):.2f}, "
            f"path difference {last.get('mean_min_path_diff_m', float('nan')) / 1e3:.2f} km; "
            f"thresholds v_xy {sep.v_xy_m / 1e3:.2f} km, v_z {sep.v_z_m / 1e3:.2f} km "
            f"({'converged' if trainer.stage_two_converged() else 'not converged'} after "
            f"{len(trainer.stage_two_changes())} stage-two epochs) -> {out}"
        )
        if spacing["table"]["all"]["pairs"]:
            print(summary_line(spacing))
    return out


def prepare_folder(out: Path, resume: bool, overwrite: bool) -> None:
    """A locked folder to train into: new, empty of model files, or one that --resume continues
    or --overwrite replaces (once the run has started: `train_locked`)."""
    present = present_model_files(out)
    if present and not (resume or overwrite):
        raise InputError(
            f"already holds a model or a training run ({', '.join(present)}): pass --resume to "
            "continue it, --overwrite to replace it, or choose a new --out",
            out,
        )
    # temporary files of a killed write (the lock: no live writer's)
    for stale in out.glob(".*.tmp"):
        stale.unlink(missing_ok=True)


def _data_path(path: Path | None) -> str | None:
    return None if path is None else str(Path(path).resolve())


def resumed_settings(
    config_path: Path, airport: Airport, data: str | None, command: TrainCommand
) -> tuple[dict, TrainConfig, ArrivalOptions, str]:
    """The saved settings, training config and data options of the run to continue, and the
    SHA-256 of the config.json read; refused if the command asks for another airport, data or
    seed, or sets an option (one that differs from its default) to another value than the
    folder's."""
    saved, cfg, sha = read_config_sha256(config_path.parent)
    options = read_data_options(saved, config_path)
    if saved["airport"] != airport.icao or int(saved["seed"]) != int(command.seed):
        raise InputError(
            f"this folder was trained for {saved['airport']} with seed {saved['seed']}: "
            "--resume keeps them",
            config_path,
        )
    if saved["data"] != data:
        raise InputError(
            f"this folder was trained on --data {saved['data'] or '(the embedded sample)'}, not "
            f"{data or '(the embedded sample)'}: --resume keeps the data",
            config_path,
        )
    for prefix, given, default, kept in (
        ("train", command.train, TrainConfig(), cfg),
        ("data-options", command.data_options, ArrivalOptions(), options),
    ):
        mine, unset, theirs = (_leaves(dataclasses.asdict(c)) for c in (given, default, kept))
        for name, value in mine.items():
            if value != unset[name] and value != theirs[name]:
                flag = f"--{prefix}.{name.replace('_', '-')}"
                raise InputError(
                    f"{flag} {_shown(value)} differs from the folder's {_shown(theirs[name])}: "
                    "--resume keeps the folder's config",
                    config_path,
                )
    return saved, cfg, options, sha


def _leaves(data: dict, prefix: str = "") -> dict:
    """{"planner.max_expansions": 150000, ...}: the settings of a nested config, flat."""
    out = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out.update(_leaves(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _shown(value) -> str:
    return " ".join(str(v) for v in value) if isinstance(value, (tuple, list)) else str(value)
