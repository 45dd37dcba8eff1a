"""The model folder `atc-irl train` writes: which files it holds, how they vouch for each other,
and the checks that refuse a folder mixing two training runs.

Write order (each file atomic, `atc_env.atomic`): config.json, split.json (names the SHA-256 of
config.json), train_log.csv (rewritten from the checkpoint, then appended row by row),
checkpoint.npz after every epoch, then at the end epochs.csv, training_curves.png, cost.npz and
last cost.json, the manifest: it names the SHA-256 of cost.npz, config.json and split.json
(`VOUCHED_FILES`). A folder without cost.json is an unfinished run (`--resume` continues it);
one whose hashes disagree mixes two runs and is refused.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from atc_env.errors import InputError, dataclass_from_json, read_json, require_mapping, require_number
from irl.costs import COST_META_FILE, COST_WEIGHTS_FILE, HASHES_FIELD, load_metadata
from irl.maxent import CHECKPOINT_FILE, LEGACY_CHECKPOINT_META, TrainConfig
from irl.split import SPLIT_FILE

CONFIG_FILE = "config.json"
LOG_FILE = "train_log.csv"
EPOCH_FILE = "epochs.csv"
CURVES_FILE = "training_curves.png"
SCHEMA_VERSION = 2  # of config.json; 2: split.json and cost.json carry content hashes

# Files whose exact bytes a finished model's cost.json vouches for (cost.npz is vouched for by
# `LearnedCost.save` itself). A further file of the model (a planner configuration, say) joins
# by being written before cost.json and listed here.
VOUCHED_FILES = (CONFIG_FILE, SPLIT_FILE)

# Everything `atc-irl train` writes, in the order `--overwrite` removes it: the manifest first,
# so that from the first removal on the folder is visibly no finished model.
MODEL_FILES = (
    COST_META_FILE, COST_WEIGHTS_FILE, EPOCH_FILE, CURVES_FILE, CHECKPOINT_FILE, LEGACY_CHECKPOINT_META,
    SPLIT_FILE, LOG_FILE, CONFIG_FILE,
)


def file_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def present_model_files(folder: Path) -> list[str]:
    return [name for name in MODEL_FILES if (folder / name).exists()]


def remove_model(folder: Path) -> None:
    """Delete a previous model's files (`--overwrite`), the manifest first; other files stay."""
    for name in MODEL_FILES:
        (folder / name).unlink(missing_ok=True)


# --------------------------------------------------------------------------------- config.json


def read_config(folder: Path) -> tuple[dict, TrainConfig]:
    """config.json of a model folder, validated: (settings, training config)."""
    path = Path(folder) / CONFIG_FILE
    settings = require_mapping(read_json(path, CONFIG_FILE), path, CONFIG_FILE)
    version = settings.get("schema_version")
    if version != SCHEMA_VERSION:
        raise InputError(
            f"schema_version {version!r}, this atc-irl reads {SCHEMA_VERSION} (an older folder has no content "
            "hashes): train again into a new --out, or pass --overwrite", path)
    for key, kinds in (("airport", str), ("data", (str, type(None)))):
        if not isinstance(settings.get(key), kinds):
            raise InputError(f"field {key!r} must be {'a string' if kinds is str else 'a path or null'}, "
                             f"found {settings.get(key)!r}", path)
    require_number(settings, "seed", path, integer=True)
    frame = require_mapping(settings.get("enu_frame"), path, "field 'enu_frame'")
    for key in ("lat0_deg", "lon0_deg", "h0_m"):
        require_number(frame, key, path, where="enu_frame.")
    return settings, dataclass_from_json(TrainConfig, settings.get("train"), path, "train")


# --------------------------------------------------------------------------------- consistency


def check_model_folder(folder: Path) -> tuple[dict, TrainConfig, dict]:
    """A finished model whose files belong together: (settings, config, cost metadata).

    Raises InputError naming the file that is missing, malformed, or from another run.
    """
    folder = Path(folder)
    meta = load_metadata(folder)  # cost.json: a finished run, validated
    settings, cfg = read_config(folder)
    vouched = meta[HASHES_FIELD]
    for name in VOUCHED_FILES:
        path = folder / name
        if name not in vouched:
            raise InputError(f"{COST_META_FILE} does not name the {name} it was trained with", folder)
        if not path.is_file():
            raise InputError(f"{name} not found (the cost was trained with one)", folder)
        if file_sha256(path) != vouched[name]:
            raise InputError(
                f"{name} is not the one {COST_META_FILE} was trained with (SHA-256 differs): the folder mixes "
                "two training runs or was edited; train again (`atc-irl train --overwrite`)", folder)
    split = require_mapping(read_json(folder / SPLIT_FILE, SPLIT_FILE), folder / SPLIT_FILE, SPLIT_FILE)
    if split.get("config_sha256") != vouched[CONFIG_FILE]:
        raise InputError(f"{SPLIT_FILE} was drawn for another config.json (its config_sha256 differs): the folder "
                         "mixes two training runs; train again (`atc-irl train --overwrite`)", folder)
    return settings, cfg, meta
