"""The project's one error type for bad input, and the readers that raise it.

Everything a user hands over (a state-vector table, a model folder, a checkpoint, a command-line
value) is checked where it is read; what is wrong raises `InputError` naming the file and the
problem (and the fix where there is one). The command line prints it as one line and exits 2;
any other exception is a bug of the program, not of the input.
"""

from __future__ import annotations

import dataclasses
import json
import math
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np


class InputError(ValueError):
    """Bad input: `path` (a file or folder, or None for an argument) and what is wrong with it."""

    def __init__(self, problem: str, path: str | Path | None = None) -> None:
        self.problem = problem
        self.path = None if path is None else str(path)
        super().__init__(problem if path is None else f"{path}: {problem}")

    def __reduce__(self):  # keep (problem, path) through pickling (pytest-xdist, multiprocessing)
        return (type(self), (self.problem, self.path))


def read_json(path: str | Path, what: str = "file") -> Any:
    """Parse a JSON file; a missing, unreadable or malformed one raises InputError naming it."""
    return read_json_bytes(path, what)[0]


def read_json_bytes(path: str | Path, what: str = "file") -> tuple[Any, bytes]:
    """`read_json`, and the bytes it parsed (one read: a content hash of exactly what was read)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(
            f"{what} not found" if not path.exists() else f"{what} is not a file", path
        )
    try:
        data = path.read_bytes()
        return json.loads(data.decode("utf-8")), data
    except UnicodeDecodeError as err:
        raise InputError(
            f"{what} is not UTF-8 text ({err.reason} at byte {err.start})", path
        ) from err
    except json.JSONDecodeError as err:
        raise InputError(
            f"{what} is not valid JSON ({err.msg} at line {err.lineno}, column {err.colno})", path
        ) from err
    except RecursionError as err:
        raise InputError(f"{what} nests too deeply to be ours", path) from err
    except OSError as err:
        raise InputError(f"cannot read {what} ({err.strerror or err})", path) from err


# What numpy raises for a truncated or garbled archive, depending on where it breaks.
_NPZ_ERRORS = (
    zipfile.BadZipFile,
    zlib.error,
    EOFError,
    ValueError,
    KeyError,
    OSError,
    NotImplementedError,
    UnicodeDecodeError,
)


def read_npz(path: str | Path, what: str = "file") -> dict[str, np.ndarray]:
    """Every array of an .npz file (never unpickling); a corrupt one raises InputError naming it."""
    path = Path(path)
    if not path.is_file():
        raise InputError(
            f"{what} not found" if not path.exists() else f"{what} is not a file", path
        )
    try:
        data = np.load(path, allow_pickle=False)
    except _NPZ_ERRORS as err:
        raise InputError(
            f"{what} is not a readable .npz archive ({type(err).__name__}: {err})", path
        ) from err
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise InputError(f"{what} is a bare .npy array, expected an .npz archive", path)
    try:
        with data:
            return {name: data[name] for name in data.files}
    except _NPZ_ERRORS as err:
        raise InputError(
            f"{what} is not a readable .npz archive ({type(err).__name__}: {err})", path
        ) from err


def require_mapping(value: Any, path: str | Path, what: str) -> dict:
    if not isinstance(value, dict):
        raise InputError(f"{what} must be a JSON object, found {type(value).__name__}", path)
    return value


def require_number(
    mapping: dict,
    key: str,
    path: str | Path,
    *,
    minimum: float | None = None,
    positive: bool = False,
    integer: bool = False,
    where: str = "",
) -> float:
    """mapping[key] as a finite number (bools are not numbers here), checked against its range."""
    name = f"{where}{key}"
    if key not in mapping:
        raise InputError(f"field {name!r} is missing", path)
    value = mapping[key]
    kinds = (int,) if integer else (int, float)
    if isinstance(value, bool) or not isinstance(value, kinds):
        kind = "an integer" if integer else "a number"
        raise InputError(f"field {name!r} must be {kind}, found {value!r}", path)
    if not np.isfinite(value):
        raise InputError(f"field {name!r} must be finite, found {value!r}", path)
    if positive and value <= 0:
        raise InputError(f"field {name!r} must be > 0, found {value!r}", path)
    if minimum is not None and value < minimum:
        raise InputError(f"field {name!r} must be >= {minimum}, found {value!r}", path)
    return value


def _matches(annotation: str, value: Any) -> bool:
    """Does a JSON value fit a dataclass field's annotation ("int | None",
    "tuple[float, float]")?"""
    for option in (a.strip() for a in annotation.split("|")):
        if option == "None" and value is None:
            return True
        if option == "bool" and isinstance(value, bool):
            return True
        if isinstance(value, bool):
            continue
        if option == "int" and isinstance(value, int):
            return True
        if option == "float" and isinstance(value, (int, float)) and math.isfinite(value):
            return True
        if option == "str" and isinstance(value, str):
            return True
        if (
            option.startswith("tuple[")
            and isinstance(value, list)
            and len(value) == option.count(",") + 1
        ):
            if all(_matches(option[6:-1].split(",")[0], v) for v in value):
                return True
    return False


def dataclass_from_json(cls: type, data: Any, path: str | Path, where: str) -> Any:
    """A frozen config dataclass from its JSON form (`dataclasses.asdict`): every field present
    (but those of the class's `JSON_ADDED`), none unknown, each of its declared type (lists
    become tuples), then the class's own checks."""
    data = require_mapping(data, path, f"field {where!r}")
    # Fields the class added after older files were written: missing, they take the value that
    # reproduces the older behaviour (the class's JSON_ADDED), so saved models keep loading.
    data = {**getattr(cls, "JSON_ADDED", {}), **data}
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown, missing = sorted(set(data) - set(fields)), sorted(set(fields) - set(data))
    if unknown or missing:
        parts = ([f"unknown field(s) {', '.join(unknown)}"] if unknown else []) + (
            [f"missing field(s) {', '.join(missing)}"] if missing else []
        )
        raise InputError(
            f"{where}: {'; '.join(parts)} (written by another version of atc-irl?)", path
        )
    values = {}
    nested = getattr(cls, "JSON_NESTED", {})  # field name -> parser of its JSON (a nested config)
    for name, f in fields.items():
        if name in nested:
            try:
                values[name] = nested[name](data[name])
            except (ValueError, TypeError) as err:
                raise InputError(f"{where}.{name}: {err}", path) from err
            continue
        if not _matches(str(f.type), data[name]):
            raise InputError(f"{where}.{name} must be {f.type}, found {data[name]!r}", path)
        values[name] = tuple(data[name]) if isinstance(data[name], list) else data[name]
    try:
        return cls(**values)
    except ValueError as err:
        raise InputError(f"{where}: {err}", path) from err


def output_folder(out: str | Path, what: str = "output folder") -> Path:
    """`out` as a folder, created if need be; an existing file or an uncreatable path is an
    InputError."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError("is a file; --out must name a folder (new or existing)", out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(f"cannot create the {what} ({err.strerror or err})", out) from err
    return out
