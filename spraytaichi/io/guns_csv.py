"""Gun tables as CSV: columns x_mm, y_mm, z_mm, dir_x, dir_y, dir_z, time_s (one gun per row).

Positions are in the workpiece frame (mm); the direction points from the gun towards the surface and
need not be normalised; time_s is the spray time of that gun configuration.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from ..deposition.coating import GunSet
from ..errors import GunTableError

GUN_COLUMNS = ("x_mm", "y_mm", "z_mm", "dir_x", "dir_y", "dir_z", "time_s")


def read_guns_csv(path: str | Path) -> GunSet:
    """Read a gun table; raise GunTableError naming the file, the row and the column of any problem."""
    path = Path(path)
    if not path.is_file():
        raise GunTableError(f"gun table not found: {path.resolve()}")
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        header = [name.strip() for name in (reader.fieldnames or [])]
        missing = [name for name in GUN_COLUMNS if name not in header]
        if missing:
            raise GunTableError(f"{path}: missing column(s) {', '.join(missing)}; the header must contain "
                                f"{','.join(GUN_COLUMNS)} (found: {','.join(header) or 'nothing'})")
        rows = []
        for line_number, row in enumerate(reader, start=2):
            row = {key.strip(): value for key, value in row.items() if key is not None}
            values = []
            for name in GUN_COLUMNS:
                text = (row.get(name) or "").strip()
                try:
                    values.append(float(text))
                except ValueError:
                    raise GunTableError(f"{path}: line {line_number}, column {name}: not a number: {text!r}") from None
            rows.append(values)
    if not rows:
        raise GunTableError(f"{path}: the gun table has a header but no rows")
    table = np.asarray(rows)
    bad = np.argwhere(~np.isfinite(table))
    if len(bad):
        row, column = bad[0]
        raise GunTableError(f"{path}: line {row + 2}, column {GUN_COLUMNS[column]}: not a finite number "
                            f"({table[row, column]}); every value must be finite")
    zero = np.flatnonzero(np.linalg.norm(table[:, 3:6], axis=1) < 1e-12)
    if len(zero):
        raise GunTableError(f"{path}: line {zero[0] + 2}: the direction (dir_x, dir_y, dir_z) has zero length")
    negative = np.flatnonzero(table[:, 6] < 0)
    if len(negative):
        raise GunTableError(f"{path}: line {negative[0] + 2}: negative spray time {table[negative[0], 6]}")
    return GunSet(table[:, :3], table[:, 3:6], table[:, 6])


def gun_table(guns: GunSet) -> tuple[str, np.ndarray]:
    """The CSV header and the rows (n_guns, 7) of a gun table, in GUN_COLUMNS order."""
    return ",".join(GUN_COLUMNS), np.column_stack([guns.positions, guns.directions, guns.times])


def write_guns_csv(path: str | Path, guns: GunSet) -> None:
    """Write a gun table that read_guns_csv reads back."""
    header, table = gun_table(guns)
    np.savetxt(path, table, delimiter=",", header=header, comments="", fmt="%.9g")
