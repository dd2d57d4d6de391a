"""Measured coating thickness as CSV, carried to the mesh vertices (thesis Sec. 3.6.2: the coating of a
real part replaces the simulation in the coating-error-controlled path update).

Two forms, told apart by the header:
- per vertex: a column thickness_mm and one row per mesh vertex, in the mesh's vertex order (other
  columns are ignored; a coating.csv this package writes, whose column is coating_mm, is read too);
- points: columns x_mm, y_mm, z_mm, thickness_mm, one row per measured point (any number, at least one),
  in the workpiece frame; each vertex gets the inverse-distance-weighted mean of its nearest
  MEASURED_NEIGHBOURS points.
A header with x_mm, y_mm, z_mm is read as points, unless the table has exactly one row per vertex and
those columns are the vertex positions (coating.csv). Thickness values must be finite and >= 0.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from ..errors import ThicknessTableError

THICKNESS_COLUMN = "thickness_mm"
SIMULATED_COLUMN = "coating_mm"  # the thickness column of coating.csv, read when thickness_mm is absent
POINT_COLUMNS = ("x_mm", "y_mm", "z_mm")
MEASURED_NEIGHBOURS = 4


def read_thickness_csv(path: str | Path, vertices: np.ndarray) -> np.ndarray:
    """The measured thickness (n,) mm at the vertices (n, 3) mm; ThicknessTableError naming the file,
    the line and the column of any problem."""
    path = Path(path)
    if not path.is_file():
        raise ThicknessTableError(f"thickness table not found: {path.resolve()}")
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        header = [name.strip() for name in (reader.fieldnames or [])]
        thickness = THICKNESS_COLUMN if THICKNESS_COLUMN in header else SIMULATED_COLUMN
        if thickness not in header:
            raise ThicknessTableError(f"{path}: missing column {THICKNESS_COLUMN}; the header must contain "
                                      f"{THICKNESS_COLUMN} (one row per vertex) or x_mm,y_mm,z_mm,{THICKNESS_COLUMN} "
                                      f"(measured points) (found: {','.join(header) or 'nothing'})")
        points = all(name in header for name in POINT_COLUMNS)
        partial = [name for name in POINT_COLUMNS if name in header]
        if partial and not points:
            missing = [name for name in POINT_COLUMNS if name not in header]
            raise ThicknessTableError(f"{path}: measured points need x_mm, y_mm and z_mm; missing {', '.join(missing)}")
        columns = (*POINT_COLUMNS, thickness) if points else (thickness,)
        table = _numbers(path, reader, columns)
    negative = np.flatnonzero(table[:, -1] < 0)
    if len(negative):
        raise ThicknessTableError(f"{path}: line {negative[0] + 2}, column {columns[-1]}: negative thickness "
                                  f"{table[negative[0], -1]}")
    vertices = np.asarray(vertices, dtype=np.float64)
    if not points or _is_vertex_table(table, vertices):
        if len(table) != len(vertices):
            raise ThicknessTableError(f"{path}: {len(table)} rows, but the mesh has {len(vertices)} vertices; a table "
                                      "without x_mm,y_mm,z_mm needs one row per vertex, in vertex order")
        return table[:, -1].copy()
    return _idw(table[:, :3], table[:, 3], vertices)


def _numbers(path: Path, reader: csv.DictReader, columns: tuple[str, ...]) -> np.ndarray:
    rows = []
    for line_number, row in enumerate(reader, start=2):
        row = {key.strip(): value for key, value in row.items() if key is not None}
        values = []
        for name in columns:
            text = (row.get(name) or "").strip()
            try:
                value = float(text)
            except ValueError:
                raise ThicknessTableError(f"{path}: line {line_number}, column {name}: not a number: {text!r}") from None
            if not np.isfinite(value):
                raise ThicknessTableError(f"{path}: line {line_number}, column {name}: not a finite number ({text}); "
                                          "every value must be finite")
            values.append(value)
        rows.append(values)
    if not rows:
        raise ThicknessTableError(f"{path}: the thickness table has a header but no rows")
    return np.asarray(rows)


def _is_vertex_table(table: np.ndarray, vertices: np.ndarray) -> bool:
    """True when the points are the vertices themselves, in order (a coating.csv of this mesh)."""
    if len(table) != len(vertices):
        return False
    return bool(np.allclose(table[:, :3], vertices, rtol=0.0, atol=1e-6 * max(1.0, np.abs(vertices).max())))


def _idw(points: np.ndarray, values: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Inverse-distance-weighted values (n,) of the nearest measured points (exact at a measured point)."""
    k = min(MEASURED_NEIGHBOURS, len(points))
    gap, near = cKDTree(points).query(vertices, k=k)
    gap, near = gap.reshape(len(vertices), k), near.reshape(len(vertices), k)
    weight = 1.0 / np.maximum(gap, 1e-9) ** 2
    return np.einsum("nk,nk->n", weight, values[near]) / weight.sum(axis=1)
