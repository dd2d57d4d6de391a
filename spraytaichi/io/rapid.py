"""Writes a RAPID module (the text of `spraytaichi.robot.rapid.rapid_module_text`) to a .mod file."""

from __future__ import annotations

from pathlib import Path

from ..errors import OutputError


def write_rapid_module(path: str | Path, text: str) -> Path:
    """Write the RAPID module text (str) to path (.mod); its folder must exist (else OutputError).
    Returns the path."""
    path = Path(path)
    if not path.parent.is_dir():
        raise OutputError(f"cannot write the RAPID module: folder {str(path.parent)!r} does not exist")
    path.write_text(text)
    return path
