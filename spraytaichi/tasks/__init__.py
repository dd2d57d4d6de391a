"""Scene tasks: one module per task kind, each with the same contract.

Every module named in TASK_MODULES defines `KIND` (its scene key) and `run(spec, context) -> TaskResult`
(see `spraytaichi.tasks.context`). The runner dispatches through `task_module`; the scene schema accepts
only the kinds listed here, so a kind without a module cannot pass validation.

A new task kind: add its spec model to `spraytaichi.scene` (a field of `TaskEntry` named like the kind),
write `spraytaichi/tasks/<kind>.py` with KIND and run, and add it below.
"""

from __future__ import annotations

import importlib
from types import ModuleType

# kind -> module; imported only when a scene runs a task of that kind (validation stays light)
TASK_MODULES: dict[str, str] = {
    "simulate": "spraytaichi.tasks.simulate",
    "cover": "spraytaichi.tasks.cover",
    "spray_path": "spraytaichi.tasks.spray_path",
    "placement": "spraytaichi.tasks.placement",
    "milling": "spraytaichi.tasks.milling",
    "relaxation": "spraytaichi.tasks.relaxation",
    "isoline_optimisation": "spraytaichi.tasks.isoline_optimisation",
}


def task_module(kind: str) -> ModuleType:
    """The module that runs tasks of this kind (KeyError for a kind without one)."""
    return importlib.import_module(TASK_MODULES[kind])
