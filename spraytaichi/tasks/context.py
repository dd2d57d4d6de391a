"""The contract between the scene runner and a task module: what a task is given, what it returns.

A task reads only its spec and the TaskContext; it returns a TaskResult holding its report (metrics,
facts, timings), the data it hands on to later tasks (a cover, a path, a placement) and the outputs to
write. The runner hands the outputs to `spraytaichi.io` (tables, text) and to render (images); a task
writes no file itself.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..deposition.gun import GunModel
from ..progress import StageTimer
from ..surface.mesh import Surface

if TYPE_CHECKING:  # the scene schema is a layer above the tasks: used for annotations only
    from ..scene import Scene


@dataclass
class TaskContext:
    """What every task of one scene run shares.

    scene / base: the validated scene and the folder its relative paths refer to; surface: the workpiece
    (with its cached solvers), bvh: its TriangleBVH; gun: the GunModel; target: thickness (n_vertices,)
    mm; seed: the random seed of the run; arch: the Taichi arch in use; timer: progress lines and stage
    timings; results: the latest TaskResult of each kind that ran before (e.g. results["cover"]).
    """

    scene: Scene
    base: Path
    surface: Surface
    bvh: Any
    gun: GunModel
    target: np.ndarray
    seed: int
    arch: str
    timer: StageTimer
    results: dict[str, TaskResult] = field(default_factory=dict)
    index: int = 0  # position of the running task in scene.tasks
    # parallel work (placement evaluations): a Dask scheduler address, or the local cluster's size
    scheduler: str | None = None
    workers: int | None = None

    def prefix(self, kind: str) -> str:
        """Sub-folder of the running task's files, e.g. '02_cover'."""
        return f"{self.index + 1:02d}_{kind}"

    def say(self, text: str) -> None:
        self.timer.say(text)

    def resolve(self, name: str) -> Path:
        """A path named in the scene: absolute as given, else relative to the scene file's folder."""
        candidate = Path(name).expanduser()
        return candidate if candidate.is_absolute() else self.base / candidate


@dataclass
class Table:
    """A CSV table: header names (comma separated) and rows (n, k), numbers written with 9 digits."""

    name: str
    header: str
    rows: np.ndarray


@dataclass
class Records:
    """A CSV table of records (one dict per row, same keys) or of pre-formatted string rows."""

    name: str
    fieldnames: list[str]
    rows: list


@dataclass
class Text:
    """A text file (e.g. a RAPID module)."""

    name: str
    text: str


@dataclass
class Image:
    """A picture: draw(path) renders it to path. optional: a renderer failure skips it with a message
    instead of failing the run."""

    name: str
    draw: Callable[[Path], object]
    optional: bool = False


Output = Table | Records | Text | Image


@dataclass
class TaskResult:
    """report: the task's entry in report.json (kind, metrics, facts; 'files' and, if absent,
    'timings_s' are filled in by the runner); handed_on: data for later tasks (CoverResult, SprayPath,
    ...); outputs: what to write, in order."""

    report: dict
    handed_on: Any = None
    outputs: list[Output] = field(default_factory=list)
