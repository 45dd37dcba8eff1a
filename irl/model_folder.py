"""The model folder `atc-irl train` writes: which files it holds, how they vouch for each other,
the checks that refuse a folder mixing two training runs, config.json and the training log.
The learned cost's own files, cost.npz and cost.json, are irl/cost_files.py (`save_cost`,
`load_learned_cost`; `load_cost` and `trained_planner` give what the planner reads); their names
are this module's too, the interface of a model folder.

Write order (each file atomic, `atc_env.atomic`), all under the folder's lock
(irl/folder_lock.py) and only once the data loaded and the split was drawn: config.json,
split.json (names the SHA-256 of config.json), train_log.csv (rewritten from the checkpoint, then
appended row by row), checkpoint.npz after every epoch, then at the end epochs.csv,
training_curves.png, cost.npz and last cost.json, the manifest: it names the SHA-256 of cost.npz,
config.json and split.json (`VOUCHED_FILES`), each of the bytes the run wrote or read as it wrote
or read them, and the SHA-256 of its own canonical content (`CONTENT_FIELD`: every other field,
so an edit of a field that changes the cost or the search is refused). A folder without
cost.json is an unfinished run (`--resume` continues it); one whose hashes disagree mixes two
runs or was edited and is refused.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
from pathlib import Path

from atc_env.atomic import atomic_write_text
from atc_env.data.cleaning import ArrivalOptions
from atc_env.errors import (
    InputError,
    dataclass_from_json,
    read_json,
    read_json_bytes,
    require_mapping,
    require_number,
)
from irl.checkpoint import CHECKPOINT_FILE, LEGACY_CHECKPOINT_META, StepRecord
from irl.config import TrainConfig

# The learned cost's files (irl/cost_files.py), re-exported as part of the folder's interface.
from irl.cost_files import (
    CONTENT_FIELD as CONTENT_FIELD,
    COST_META_FILE as COST_META_FILE,
    COST_WEIGHTS_FILE as COST_WEIGHTS_FILE,
    FORMAT_VERSION as FORMAT_VERSION,
    HASHES_FIELD as HASHES_FIELD,
    NOT_A_MODEL_HINT as NOT_A_MODEL_HINT,
    OLD_FORMATS as OLD_FORMATS,
    content_sha256 as content_sha256,
    cost_metadata as cost_metadata,
    load_cost as load_cost,
    load_learned_cost as load_learned_cost,
    load_metadata as load_metadata,
    save_cost as save_cost,
    trained_planner as trained_planner,
)
from irl.split import SPLIT_FILE

CONFIG_FILE = "config.json"
LOG_FILE = "train_log.csv"
EPOCH_FILE = "epochs.csv"
CURVES_FILE = "training_curves.png"
SCHEMA_VERSION = 2  # of config.json; 2: split.json and cost.json carry content hashes

# Files whose exact bytes a finished model's cost.json vouches for (cost.npz is vouched for by
# `save_cost` itself). A further file of the model (a planner configuration, say) joins
# by being written before cost.json and listed here.
VOUCHED_FILES = (CONFIG_FILE, SPLIT_FILE)

# Everything `atc-irl train` writes, in the order `--overwrite` removes it: the manifest first,
# so that from the first removal on the folder is visibly no finished model.
MODEL_FILES = (
    COST_META_FILE,
    COST_WEIGHTS_FILE,
    EPOCH_FILE,
    CURVES_FILE,
    CHECKPOINT_FILE,
    LEGACY_CHECKPOINT_META,
    SPLIT_FILE,
    LOG_FILE,
    CONFIG_FILE,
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
    return read_config_sha256(folder)[:2]


def read_config_sha256(folder: Path) -> tuple[dict, TrainConfig, str]:
    """`read_config`, and the SHA-256 of the bytes it read (one read)."""
    path = Path(folder) / CONFIG_FILE
    settings, raw = read_json_bytes(path, CONFIG_FILE)
    settings = require_mapping(settings, path, CONFIG_FILE)
    version = settings.get("schema_version")
    if version != SCHEMA_VERSION:
        raise InputError(
            f"schema_version {version!r}, this atc-irl reads {SCHEMA_VERSION} (an older folder "
            "has no content hashes): train again into a new --out, or pass --overwrite",
            path,
        )
    for key, kinds in (("airport", str), ("data", (str, type(None)))):
        if not isinstance(settings.get(key), kinds):
            raise InputError(
                f"field {key!r} must be {'a string' if kinds is str else 'a path or null'}, "
                f"found {settings.get(key)!r}",
                path,
            )
    require_number(settings, "seed", path, integer=True)
    frame = require_mapping(settings.get("enu_frame"), path, "field 'enu_frame'")
    for key in ("lat0_deg", "lon0_deg", "h0_m"):
        require_number(frame, key, path, where="enu_frame.")
    read_data_options(settings, path)
    return (
        settings,
        dataclass_from_json(TrainConfig, settings.get("train"), path, "train"),
        hashlib.sha256(raw).hexdigest(),
    )


def read_data_options(settings: dict, path: Path) -> ArrivalOptions:
    """The arrival options a model folder's flights were loaded with (config.json's
    `data_options`; a folder written before the field was trained with the defaults)."""
    if "data_options" not in settings:
        return ArrivalOptions()
    return dataclass_from_json(ArrivalOptions, settings["data_options"], path, "data_options")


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
            raise InputError(
                f"{COST_META_FILE} does not name the {name} it was trained with", folder
            )
        if not path.is_file():
            raise InputError(f"{name} not found (the cost was trained with one)", folder)
        if file_sha256(path) != vouched[name]:
            raise InputError(
                f"{name} is not the one {COST_META_FILE} was trained with (SHA-256 differs): the "
                "folder mixes two training runs or was edited; train again "
                "(`atc-irl train --overwrite`)",
                folder,
            )
    split = require_mapping(
        read_json(folder / SPLIT_FILE, SPLIT_FILE), folder / SPLIT_FILE, SPLIT_FILE
    )
    if split.get("config_sha256") != vouched[CONFIG_FILE]:
        raise InputError(
            f"{SPLIT_FILE} was drawn for another config.json (its config_sha256 differs): the "
            "folder mixes two training runs; train again (`atc-irl train --overwrite`)",
            folder,
        )
    return settings, cfg, meta


# --------------------------------------------------------------------------------- the logs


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


def read_records(folder: Path) -> list[StepRecord]:
    """The per-iteration log of a model folder as `StepRecord`s (InputError for a malformed row)."""
    kinds = {f.name: f.type for f in dataclasses.fields(StepRecord)}
    parse = {
        "int": int,
        "float": float,
        "str": str,
        "bool": lambda v: {"True": True, "False": False}[v],
    }
    records = []
    for k, row in enumerate(read_log(folder)):
        try:
            records.append(StepRecord(**{name: parse[kinds[name]](row[name]) for name in kinds}))
        except (KeyError, TypeError, ValueError) as err:
            raise InputError(
                f"row {k + 1} is not a log row of this atc-irl ({err!r})", Path(folder) / LOG_FILE
            ) from err
    return records
