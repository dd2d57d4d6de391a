"""CSV and text files of a result folder: numeric tables, record tables, plain text.

The only writers of tables in the package (besides the guns CSV of `io.guns_csv`): tasks describe
what to write (spraytaichi.tasks.context.Table / Records / Text) and the runner calls these.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np


def write_table(path: Path, header: str, rows: np.ndarray) -> None:
    """A numeric table (n, k) as CSV: one header line (k comma-separated names), numbers with 9
    significant digits."""
    np.savetxt(path, np.asarray(rows), delimiter=",", fmt="%.9g", comments="", header=header)


def write_records(path: Path, fieldnames: list[str], rows: list) -> None:
    """A CSV of records: rows are dicts keyed by fieldnames, or sequences already in column order (their
    values written as given, e.g. pre-formatted strings)."""
    with open(path, "w", newline="") as handle:
        if rows and isinstance(rows[0], dict):
            writer = csv.DictWriter(handle, fieldnames=fieldnames)
            writer.writeheader()
            writer.writerows(rows)
            return
        writer = csv.writer(handle)
        writer.writerow(fieldnames)
        writer.writerows(rows)


def write_text(path: Path, text: str) -> None:
    """A text file (e.g. a RAPID module), written as given."""
    path.write_text(text)
