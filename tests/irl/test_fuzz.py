"""Fuzzing the readers with corrupted real input: state-vector tables and model folders.

The invariant, for every case: the reader returns valid flights (or a valid cost, checkpoint,
model folder), or raises the project's `InputError`; never another exception, never a hang.
Cases start from real recorded rows (two LFPG arrivals of the embedded OpenSky sample) and a
real small training run, then break them the way files break: columns dropped, renamed or
retyped; NaN, inf and out-of-range values; duplicated, shuffled and missing rows; bytes of the
csv, csv.gz and parquet file flipped or cut; model files with flipped or cut bytes, or edited
into the wrong schema (with their content hashes re-stamped, so the validators, not the hashes,
must catch it); and plausible edits of the cost.json fields that change the cost or the search
(grid, defaults, thresholds, planner, airport, frame, data), which its own content hash must
catch, whatever else is re-stamped.

`hypothesis.event` records each outcome; the counts in docs/robustness.md, "Fuzzing", come from
    pytest tests/irl/test_fuzz.py --hypothesis-profile=explore --hypothesis-show-statistics
"""

from __future__ import annotations

import gzip
import hashlib
import io
import json
import os
import re
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import fuzz_examples, no_hang
from hypothesis import HealthCheck, event, example, given, reject, settings
from hypothesis import strategies as st

from atc_env.data.flight import Flight
from atc_env.data.load import load_arrivals
from atc_env.data.readers import sample_path
from atc_env.errors import InputError
from irl.checkpoint import CHECKPOINT_FILE
from irl.maxent import MaxEntTrainer
from irl.model_folder import (
    CONFIG_FILE,
    CONTENT_FIELD,
    COST_META_FILE,
    COST_WEIGHTS_FILE,
    HASHES_FIELD,
    VOUCHED_FILES,
    check_model_folder,
    content_sha256,
    load_cost,
    load_learned_cost,
    read_config,
)
from irl.split import SPLIT_FILE, read_split

FUZZ = settings(
    max_examples=fuzz_examples(), deadline=None, suppress_health_check=list(HealthCheck)
)


# Error messages -> the kind counted in the statistics.
KINDS = [
    ("the header has", "too many columns"),
    ("higher than aircraft fly", "implausible altitudes"),
    ("read as metres", "implausible altitudes"),
    ("missing column", "missing column"),
    ("appear more than once", "repeated column"),
    ("cannot read", "unreadable file"),
    ("mixes epoch", "mixed time units"),
    ("cannot parse times", "bad times"),
    ("no finite numbers", "non-numeric column"),
    ("true/false", "non-numeric column"),
    ("no usable state vectors", "no row survives cleaning"),
    ("no complete arrivals", "no complete arrival"),
    ("NaN", "all altitudes missing"),
    ("time value", "all times missing"),
    ("non-empty", "wrong type or range"),
    ("empty", "empty table"),
    ("settings lack", "missing field"),
    ("do not fit", "wrong type or range"),
    ("could not convert", "wrong type or range"),
    ("need eps", "wrong type or range"),
    ("edited or mixes", "cost.json edited"),
    ("SHA-256", "content hash differs"),
    ("not valid JSON", "bad JSON"),
    ("not UTF-8", "bad JSON"),
    ("npz", "unreadable npz"),
    (".npy", "unreadable npz"),
    ("must be", "wrong type or range"),
    ("missing", "missing field"),
    ("unknown field", "unknown field"),
    ("version", "schema version"),
    ("was written", "foreign checkpoint"),
    ("differ", "inconsistent arrays"),
    ("distinct", "inconsistent arrays"),
    ("holds", "inconsistent arrays"),
    ("not in the loaded data", "foreign split"),
    ("listed twice", "foreign split"),
    ("lists no", "foreign split"),
    ("not found", "missing file"),
    ("needs an", "missing field"),
    ("is not the one", "mixed folder"),
    ("does not name", "mixed folder"),
    ("was drawn for", "mixed folder"),
    ("not a checkpoint", "foreign checkpoint"),
    ("outside", "wrong type or range"),
]


def kind_of(error: InputError) -> str:
    for needle, kind in KINDS:
        if needle in error.problem:
            return kind
    return "other InputError"


# (test, outcome) -> cases, for docs/robustness.md ("Fuzzing"): FUZZ_COUNTS=path.json writes them
COUNTS: Counter = Counter()


def outcome(test: str, what: str) -> None:
    event(f"{test}: {what}")
    COUNTS[f"{test}: {what}"] += 1


@pytest.fixture(scope="module", autouse=True)
def write_counts():
    yield
    if os.environ.get("FUZZ_COUNTS"):
        Path(os.environ["FUZZ_COUNTS"]).write_text(
            json.dumps(dict(sorted(COUNTS.items())), indent=2)
        )


# ------------------------------------------------------------------ state-vector tables


@pytest.fixture(scope="module")
def rows() -> pd.DataFrame:
    """Every third row of two real LFPG arrivals (traffic naming): small, and still complete."""
    with gzip.open(sample_path(), "rt") as f:
        table = pd.DataFrame.from_records(json.load(f))
    table["icao24"] = table["icao24"].astype(str)
    return table[table["icao24"].isin(("0101de", "44039e"))].iloc[::3].reset_index(drop=True)


COLUMNS = [
    "timestamp",
    "icao24",
    "callsign",
    "latitude",
    "longitude",
    "altitude",
    "onground",
    "track",
]
VALUES = [
    np.nan,
    np.inf,
    -np.inf,
    95.0,
    -95.0,
    200.0,
    -1e6,
    1e12,
    0.0,
    -1.0,
    1.6e9,
    1.6e12,
    "x",
    "",
]


@st.composite
def corruptions(draw):
    """A list of (operation, arguments) applied in order to the real rows."""
    ops = []
    for _ in range(draw(st.integers(0, 4))):
        op = draw(
            st.sampled_from(
                ["drop", "rename", "retype", "values", "duplicate", "shuffle", "gap", "ms_to_s"]
            )
        )
        col = draw(st.sampled_from(COLUMNS))
        if op == "rename":
            ops.append(
                (
                    op,
                    col,
                    draw(
                        st.sampled_from(["lat", "time", "Latitude", "latitude", "x", "altitude "])
                    ),
                )
            )
        elif op == "retype":
            ops.append(
                (
                    op,
                    col,
                    draw(st.sampled_from(["str", "garbage", "bool", "int", "datetime", "empty"])),
                )
            )
        elif op == "values":
            ops.append(
                (
                    op,
                    col,
                    draw(st.sampled_from(VALUES)),
                    draw(st.floats(0.0, 1.0)),
                    draw(st.integers(0, 2**16)),
                )
            )
        elif op in ("duplicate", "shuffle", "gap", "ms_to_s"):
            ops.append((op, col, draw(st.floats(0.0, 1.0)), draw(st.integers(0, 2**16))))
        else:
            ops.append((op, col))
    return ops


def corrupt_table(table: pd.DataFrame, ops) -> pd.DataFrame:
    t = table.copy()
    n = len(t)
    for op, col, *args in ops:
        if col not in t.columns and op not in ("duplicate", "shuffle", "gap"):
            continue
        if op == "drop":
            t = t.drop(columns=[col])
        elif op == "rename":
            t = t.rename(columns={col: args[0]})
        elif op == "retype":
            kind = args[0]
            if kind == "str":
                t[col] = t[col].astype(str)
            elif kind == "garbage":
                t[col] = [f"#{i}?" for i in range(len(t))]
            elif kind == "bool":
                t[col] = np.arange(len(t)) % 2 == 0
            elif kind == "int":
                t[col] = pd.to_numeric(t[col], errors="coerce").fillna(0).astype(np.int64)
            elif kind == "datetime":
                t[col] = pd.Timestamp("2021-10-07T12:00:00Z")
            else:
                t[col] = ""
        elif op == "values":
            value, fraction, seed = args
            mask = np.random.default_rng(seed).random(len(t)) < fraction
            t[col] = t[col].astype(object)
            t.loc[mask, col] = value
        elif op == "duplicate":
            fraction, seed = args
            idx = (
                np.random.default_rng(seed).choice(len(t), size=int(fraction * len(t)) + 1)
                if len(t)
                else []
            )
            t = pd.concat([t, t.iloc[idx]], ignore_index=True)
        elif op == "shuffle":
            t = t.sample(frac=1.0, random_state=args[1]).reset_index(drop=True)
        elif op == "gap":
            fraction, seed = args
            start = int(fraction * len(t))
            t = pd.concat([t.iloc[:start], t.iloc[start + n // 3 :]], ignore_index=True)
        elif op == "ms_to_s" and col == "timestamp":
            fraction, seed = args
            mask = np.random.default_rng(seed).random(len(t)) < fraction
            values = pd.to_numeric(t[col], errors="coerce").to_numpy(dtype=float)
            t[col] = np.where(mask, values / 1000.0, values)
    return t


def write_table(table: pd.DataFrame, path: Path) -> None:
    if path.name.endswith(".parquet"):
        for (
            col
        ) in table.columns:  # parquet needs one type a column: mixed object columns become text
            if table[col].dtype == object:
                table[col] = table[col].map(lambda v: None if v is None else str(v))
        table.to_parquet(path)
    elif path.name.endswith(".json"):
        table.to_json(path, orient="records", date_format="iso")
    else:
        table.to_csv(path, index=False)


def corrupt_bytes(path: Path, how: str, where: float, seed: int) -> None:
    data = bytearray(path.read_bytes())
    if how == "cut":
        data = data[: int(where * len(data))]
    elif how == "flip" and data:
        rng = np.random.default_rng(seed)
        for i in rng.choice(len(data), size=min(len(data), 1 + seed % 8), replace=False):
            data[i] ^= int(rng.integers(1, 256))
    path.write_bytes(bytes(data))


def check_flights(flights) -> None:
    """What a valid result is: complete arrivals, finite, on increasing times."""
    assert isinstance(flights, list) and flights
    for f in flights:
        assert isinstance(f, Flight) and f.airport == "LFPG" and isinstance(f.icao24, str)
        assert len(f) >= 2 and np.all(np.diff(f.t) > 0)
        for a in (f.t, f.x, f.y, f.z, f.phi):
            assert np.all(np.isfinite(a))
        assert np.all(np.abs(f.phi) <= np.pi)
        assert np.hypot(f.x[0], f.y[0]) >= 100e3


@FUZZ
# found by the explore profile: flipped bytes left invalid UTF-8 in a parquet text column
@example(
    ops=[("values", "track", np.nan, 0.5, 253)],
    suffix=".parquet",
    damage="flip",
    where=0.0,
    seed=42,
)
@given(
    ops=corruptions(),
    suffix=st.sampled_from([".csv", ".csv.gz", ".parquet", ".json"]),
    damage=st.sampled_from(["none", "none", "cut", "flip"]),
    where=st.floats(0.0, 1.0),
    seed=st.integers(0, 2**16),
)
def test_corrupt_state_vector_tables(rows, tmp_path_factory, ops, suffix, damage, where, seed):
    path = tmp_path_factory.mktemp("fuzz") / f"states{suffix}"
    try:
        write_table(corrupt_table(rows, ops), path)
    except Exception:  # the corruption is not writable in this format (pyarrow types): not a case
        reject()
    if damage != "none":
        corrupt_bytes(path, damage, where, seed)
    with no_hang():
        try:
            flights = load_arrivals("LFPG", path, cache=False)
        except InputError as error:
            assert str(path) in str(error) or error.path is not None
            outcome("data", f"InputError: {kind_of(error)}")
            return
    check_flights(flights)
    outcome("data", f"valid, {len(flights)} arrival(s)")


# ------------------------------------------------------------------ model folders and checkpoints


@pytest.fixture(scope="module")
def model(tmp_path_factory, lfpg_arrivals):
    """A real, finished, small model folder (expert-only epochs: no planning, seconds)."""
    from irl.commands.options import TrainCommand
    from irl.commands.train import run as train
    from irl.config import TrainConfig

    out = tmp_path_factory.mktemp("model")
    cfg = TrainConfig(
        epochs=2, warmup_epochs=2, stage_two_epochs=0, max_train_flights=3, spread=None
    )
    train(TrainCommand(out=out, train=cfg), quiet=True)
    return out


def restamp(folder: Path, content: bool = True) -> None:
    """Re-write cost.json's content hashes for the files as they are now (an edit made on purpose),
    with `content` its hash of its own content too."""
    meta_path = folder / COST_META_FILE
    try:
        meta = json.loads(meta_path.read_text())
    except Exception:
        return
    if isinstance(meta, dict) and isinstance(meta.get(HASHES_FIELD), dict):
        for name in (COST_WEIGHTS_FILE, *VOUCHED_FILES):
            if (folder / name).exists():
                meta[HASHES_FIELD][name] = hashlib.sha256((folder / name).read_bytes()).hexdigest()
    if content and isinstance(meta, dict) and CONTENT_FIELD in meta:
        meta[CONTENT_FIELD] = content_sha256(meta)
    meta_path.write_text(json.dumps(meta))


JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**6), 10**6)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=8,
)


def _paths(value, prefix=()):
    """Every (path of keys, value) in a JSON document."""
    yield prefix, value
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _paths(v, prefix + (i,))


def _set(doc, path, value):
    if not path:
        return value
    target = doc
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return doc


def edit_json(path: Path, pick: int, value, delete: bool) -> None:
    doc = json.loads(path.read_text())
    paths = list(_paths(doc))
    where = paths[pick % len(paths)][0]
    if delete and where:
        parent = doc
        for key in where[:-1]:
            parent = parent[key]
        del parent[where[-1]]
    else:
        doc = _set(doc, where, value)
    path.write_text(json.dumps(doc))


def edit_npz(path: Path, name_pick: int, how: str, seed: int) -> None:
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    name = sorted(arrays)[name_pick % len(arrays)]
    a = arrays[name]
    rng = np.random.default_rng(seed)
    if how == "drop":
        del arrays[name]
    elif how == "shorten" and a.ndim == 1:
        arrays[name] = a[: len(a) // 2]
    elif how == "nan" and a.dtype.kind == "f" and a.size:
        a = a.copy()
        a[rng.integers(a.size)] = np.nan
        arrays[name] = a
    elif how == "negative" and a.dtype.kind == "f" and a.size:
        arrays[name] = -np.abs(a) - 1.0
    elif how == "retype":
        arrays[name] = a.astype(str) if a.dtype.kind != "U" else np.array([1, 2, 3])
    elif how == "reshape":
        arrays[name] = np.atleast_2d(a)
    elif how == "duplicate" and a.ndim == 1 and a.size > 1:
        arrays[name] = np.concatenate([a[:1], a[:-1]])
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    path.write_bytes(buffer.getvalue())


MODEL_FILES = [COST_WEIGHTS_FILE, COST_META_FILE, CONFIG_FILE, SPLIT_FILE, CHECKPOINT_FILE]


@st.composite
def folder_damage(draw):
    name = draw(st.sampled_from(MODEL_FILES))
    if name.endswith(".json"):
        how = draw(st.sampled_from(["flip", "cut", "edit", "edit", "delete", "replace"]))
    else:
        how = draw(
            st.sampled_from(
                [
                    "flip",
                    "cut",
                    "empty",
                    "drop",
                    "shorten",
                    "nan",
                    "negative",
                    "retype",
                    "reshape",
                    "duplicate",
                    "meta",
                    "npy",
                ]
            )
        )
    return (
        name,
        how,
        draw(st.integers(0, 2**16)),
        draw(st.floats(0.0, 1.0)),
        draw(JSON_VALUES),
        draw(st.booleans()),
    )


def damage_folder(folder: Path, damages) -> None:
    for name, how, seed, where, value, stamp in damages:
        path = folder / name
        if how in ("flip", "cut"):
            corrupt_bytes(path, how, where, seed)
        elif how == "empty":
            path.write_bytes(b"")
        elif how == "npy":  # a bare array where an archive belongs
            buffer = io.BytesIO()
            np.save(buffer, np.random.default_rng(seed).random(seed % 5))
            path.write_bytes(buffer.getvalue())
        elif how == "edit" or how == "delete":
            edit_json(path, seed, value, delete=how == "delete")
        elif how == "replace":
            path.write_text(json.dumps(value))
        elif how == "meta":
            edit_npz_meta(path, seed, value)
        else:
            edit_npz(path, seed, how, seed)
        if stamp:
            restamp(folder)


def edit_npz_meta(path: Path, pick: int, value) -> None:
    """Edit the JSON 'meta' entry of the checkpoint (or add one to the cost) into another schema."""
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    doc = json.loads(str(arrays["meta"])) if "meta" in arrays else {}
    paths = list(_paths(doc))
    doc = _set(doc, paths[pick % len(paths)][0], value)
    arrays["meta"] = np.array(json.dumps(doc))
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    path.write_bytes(buffer.getvalue())


def check_everything(folder: Path, flights) -> list[str]:
    """Run every reader of a model folder; return what each read validly (or raise InputError)."""
    ok = []
    cost = load_cost(folder)
    assert np.all(np.isfinite(cost.routing.weights)) and np.all(cost.routing.weights >= 0)
    assert cost.separation.v_xy >= 0 and cost.separation.v_z >= 0
    ok.append("cost")
    settings_, cfg, _ = check_model_folder(folder)
    split = read_split(folder, flights)
    assert not set(split.train) & set(split.heldout)
    ok.append("folder")
    trainer = MaxEntTrainer(
        flights, split.train, cfg, seed=settings_["seed"], checkpoint_dir=folder
    )
    assert trainer.load_checkpoint()
    assert len(trainer.records) == trainer.epochs_done * len(trainer.train)
    assert np.all(trainer.model.routing.weight.detach().numpy() >= 0)
    ok.append("checkpoint")
    return ok


@pytest.mark.filterwarnings("ignore::hypothesis.errors.HypothesisWarning")  # the repr of 48 flights
@FUZZ
@given(damages=st.lists(folder_damage(), min_size=1, max_size=3))
def test_corrupt_model_folders(model, lfpg_arrivals, tmp_path_factory, damages):
    folder = tmp_path_factory.mktemp("damaged") / "model"
    shutil.copytree(model, folder)
    try:
        damage_folder(folder, damages)
    except Exception:
        reject()  # the damage itself needs a readable file (editing one already cut): not a case
    with no_hang():
        try:
            ok = check_everything(folder, lfpg_arrivals)
        except InputError as error:
            outcome("model", f"InputError: {kind_of(error)}")
            if kind_of(error) == "other InputError":
                print("other InputError:", error.problem)
            return
    outcome("model", f"valid ({', '.join(ok)})")


# cost.json's fields that change the cost or the search (the rest: counts, seconds, epochs, its
# hashes)
MEANINGFUL = (
    "routing",
    "separation",
    "train",
    "airport",
    "enu_frame",
    "data",
    "data_options",
    "seed",
    HASHES_FIELD,
)


@st.composite
def meaning_edits(draw):
    """(which meaning-bearing field, how: a nudge of its value, another JSON value or a deletion,
    the value, whether the file hashes are re-stamped: everything but cost.json's own content
    hash)."""
    return (
        draw(st.integers(0, 2**16)),
        draw(st.sampled_from(["nudge", "nudge", "replace", "delete"])),
        draw(JSON_VALUES),
        draw(st.floats(1e-6, 0.5)) * draw(st.sampled_from([-1, 1])),
        draw(st.booleans()),
    )


def nudged(value, by: float, other):
    """A plausible edit: a number moved by a fraction of itself, a string or flag changed."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + max(1, int(abs(value * by)))
    if isinstance(value, float):
        return value * (1.0 + by) if value else by
    if isinstance(value, str):
        return value + "x" if by > 0 else value[:-1]
    return other


@pytest.mark.filterwarnings("ignore::hypothesis.errors.HypothesisWarning")
@FUZZ
@given(edit=meaning_edits())
def test_edits_of_meaningful_cost_json_fields_are_caught(
    model, lfpg_arrivals, tmp_path_factory, edit
):
    pick, how, other, by, stamp_files = edit
    folder = tmp_path_factory.mktemp("edited") / "model"
    shutil.copytree(model, folder)
    meta = json.loads((folder / COST_META_FILE).read_text())
    leaves = [(p, v) for p, v in _paths(meta) if p and p[0] in MEANINGFUL]
    where, old = leaves[pick % len(leaves)]
    if how == "delete":
        parent = meta
        for key in where[:-1]:
            parent = parent[key]
        del parent[where[-1]]
    else:
        new = nudged(old, by, other) if how == "nudge" else other
        if json.dumps(new) == json.dumps(old):
            reject()  # no edit
        meta = _set(meta, where, new)
    (folder / COST_META_FILE).write_text(json.dumps(meta, indent=2))
    if (
        stamp_files and where[0] != HASHES_FIELD
    ):  # (re-stamping an edited file hash would undo the edit)
        restamp(folder, content=False)
    with no_hang():
        with pytest.raises(InputError) as caught:  # never valid, never another exception
            check_everything(folder, lfpg_arrivals)
    outcome("edited cost.json", f"InputError: {kind_of(caught.value)}")
    assert kind_of(caught.value) == "cost.json edited", caught.value


def test_an_undamaged_model_reads_back(model, lfpg_arrivals):
    """The fuzz baseline: the real folder itself is valid everywhere (so errors come from the
    damage)."""
    assert check_everything(model, lfpg_arrivals) == ["cost", "folder", "checkpoint"]
    settings_, cfg = read_config(model)
    assert cfg.max_train_flights == 3 and settings_["airport"] == "LFPG"
    assert re.fullmatch(
        "[0-9a-f]{64}", json.loads((model / COST_META_FILE).read_text())[HASHES_FIELD][CONFIG_FILE]
    )
    assert load_learned_cost(model).routing.weight.shape[0] > 0
