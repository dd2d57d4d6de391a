"""Result folders that are complete or absent.

`ResultFolder` writes into a hidden temporary folder beside the destination and moves it into place
only when the run succeeded, so a failed run never leaves a folder that looks like a finished result.
An existing destination is replaced only if it is an earlier spraytaichi result (it has a report.json)
or empty; anything else is refused, as is a destination that is a file.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..errors import OutputError


def check_destination(destination: Path) -> None:
    """Raise OutputError if the destination cannot become a result folder."""
    if destination.exists() and not destination.is_dir():
        raise OutputError(f"output path is an existing file, not a folder: {destination.resolve()}")
    if destination.is_dir() and any(destination.iterdir()) and not (destination / "report.json").is_file():
        raise OutputError(f"output folder {destination.resolve()} is not empty and holds no spraytaichi report.json; "
                          "refusing to replace it (choose another --out)")
    parent = destination.resolve().parent
    if parent.exists() and not parent.is_dir():
        raise OutputError(f"cannot create output folder: {parent} is a file")


class ResultFolder:
    """Context manager: `with ResultFolder(dest) as folder:` write into folder.path; on success the
    temporary folder replaces dest, on an exception it is deleted and dest is left untouched."""

    def __init__(self, destination: str | Path):
        self.destination = Path(destination)
        check_destination(self.destination)
        self.path: Path | None = None

    def __enter__(self) -> ResultFolder:
        parent = self.destination.resolve().parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise OutputError(f"cannot create output folder {parent}: {error}") from None
        self.path = Path(tempfile.mkdtemp(prefix=f".{self.destination.name}.partial-", dir=parent))
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is not None:
            shutil.rmtree(self.path, ignore_errors=True)
            return False
        old = None
        if self.destination.exists():
            old = self.destination.with_name(f".{self.destination.name}.old-{os.getpid()}")
            self.destination.rename(old)
        os.rename(self.path, self.destination)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return False

    def file(self, name: str) -> Path:
        """Path of a file inside the temporary folder (sub-folders are created)."""
        target = self.path / name
        target.parent.mkdir(parents=True, exist_ok=True)
        return target


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"cannot write {type(value).__name__} to JSON")


def write_json(path: Path, data: dict) -> None:
    """Write JSON with numpy values converted; NaN is refused so a report never hides a failure."""
    path.write_text(json.dumps(data, indent=2, default=_json_default, allow_nan=False) + "\n")
