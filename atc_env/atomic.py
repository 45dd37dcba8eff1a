"""Atomic file writes: a reader (or a run resumed after a kill) sees the old file or the whole
new one, never a part.

One rule for every file the project writes: write a hidden temporary file in the same folder,
flush it to disk, rename it over the target (`os.replace` is atomic on POSIX and Windows), then
flush the folder entry. A kill can leave a hidden `.NAME.*.tmp` file behind; nothing reads it.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any, BinaryIO, Callable

import numpy as np


def atomic_write(path: str | Path, write: Callable[[BinaryIO], None]) -> None:
    """Call `write(file)` on a temporary file and rename it over `path` once it is complete."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes the file private; ours are ordinary files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_folder(path.parent)


def _fsync_folder(folder: Path) -> None:
    """Persist the rename itself (POSIX); folders cannot be opened this way on Windows."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    atomic_write(path, lambda fh: fh.write(data))


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def json_bytes(value: Any) -> bytes:
    """The bytes `atomic_write_json` writes for `value`."""
    return (json.dumps(value, indent=2, allow_nan=False) + "\n").encode("utf-8")


def atomic_write_json(path: str | Path, value: Any) -> bytes:
    """Strict JSON (NaN and inf are refused: turn them into null first, `json_safe`); returns the
    bytes written (for a content hash of exactly what is on disk)."""
    data = json_bytes(value)
    atomic_write_bytes(path, data)
    return data


def json_safe(value):
    """NaN and inf become null (strict JSON)."""
    if isinstance(value, float) and not np.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An .npz archive (what `np.savez` writes) with fixed entry dates, so equal arrays give equal
    bytes: a content hash of the file then identifies its arrays, across runs."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as archive:
        for name, value in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            with archive.open(info, "w", force_zip64=True) as entry:
                np.lib.format.write_array(entry, np.asanyarray(value), allow_pickle=False)
    return buffer.getvalue()


def atomic_savez(path: str | Path, arrays: dict[str, np.ndarray]) -> bytes:
    """Write an .npz atomically; returns its bytes (for a content hash)."""
    data = npz_bytes(arrays)
    atomic_write_bytes(path, data)
    return data
