"""Result folders that are complete or absent.

`ResultFolder` writes into a hidden temporary folder beside the destination and moves it into place
only when the run succeeded, so a failed run never leaves a folder that looks like a finished result.

The tool never deletes a file it did not write. Every result folder holds a manifest (MANIFEST_NAME,
the list of the files the run wrote). An existing destination is replaced only if it is empty or if
every file in it is in its manifest; a folder holding anything else (notes, a file of another tool) is
refused with a message that names the file. A result of a version before the manifest is recognised by
its report.json and the file lists in it. A destination that is a file is refused too.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..errors import OutputError

MANIFEST_NAME = "manifest.json"


def files_in(folder: Path) -> list[str]:
    """Every file and link under folder, as sorted POSIX paths relative to it (empty folders left out)."""
    return sorted(path.relative_to(folder).as_posix() for path in folder.rglob("*")
                  if path.is_file() or path.is_symlink())


def written_by_spraytaichi(folder: Path) -> set[str] | None:
    """The files an earlier run says it wrote into folder: its manifest, or for a result of a version
    before the manifest, report.json and the files its tasks list; None if neither can be read."""
    manifest = folder / MANIFEST_NAME
    try:
        if manifest.is_file():
            return set(json.loads(manifest.read_text())["files"]) | {MANIFEST_NAME}
        report = json.loads((folder / "report.json").read_text())
        return {"report.json"} | {name for task in report.get("tasks", []) for name in task.get("files", [])}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


def check_destination(destination: Path) -> None:
    """Raise OutputError if the destination cannot become a result folder: it is a file, or a folder
    that holds a file no spraytaichi run wrote there."""
    if destination.exists() and not destination.is_dir():
        raise OutputError(f"output path is an existing file, not a folder: {destination.resolve()}")
    present = files_in(destination) if destination.is_dir() else []
    if present:
        known = written_by_spraytaichi(destination)
        if known is None:
            raise OutputError(f"output folder {destination.resolve()} is not empty and is not a spraytaichi result "
                              f"(no {MANIFEST_NAME}); refusing to replace it (choose another --out)")
        foreign = [name for name in present if name not in known]
        if foreign:
            more = f" and {len(foreign) - 1} more" if len(foreign) > 1 else ""
            raise OutputError(f"output folder {destination.resolve()} holds {foreign[0]}{more}, which spraytaichi did "
                              "not write; refusing to replace the folder (move the file away or choose another --out)")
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
        try:
            manifest = {"tool": "spraytaichi", "files": sorted(files_in(self.path) + [MANIFEST_NAME])}
            (self.path / MANIFEST_NAME).write_text(json.dumps(manifest, indent=1) + "\n")
            check_destination(self.destination)  # a file may have appeared there while the run went on
        except BaseException:
            shutil.rmtree(self.path, ignore_errors=True)
            raise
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
