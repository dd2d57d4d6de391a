"""The robot-cell chain of the `placement` task with `tool_path: from_spray_path` (issue 15 part 1).

Not a task kind of its own: helpers that `tasks.placement` calls.

1. `chain_tool_path`: the gun poses and time stamps of the latest earlier `spray_path` task as a tool
   path (spraytaichi.paths.tool_path.spray_tool_path), re-sampled to about n_poses poses.
2. `execute`: for the placement found, the joint trajectory under the joint speed limits
   (spraytaichi.robot.time_law: moves that need more than a joint's speed are slowed there), the RAPID
   spray program of that trajectory (spraytaichi.robot.rapid.spray_program_text), and the executed-
   coating check: the trajectory sampled at the controller rate, its TCP path in the workpiece frame
   (spraytaichi.robot.execution) simulated with the deposition kernels and compared with the coating
   the spray path plans (the spray_path task's own simulation, repeated here for its heights).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..deposition.metrics import relative_error_percent
from ..errors import SceneError
from ..paths.spray_path import path_guns
from ..paths.tool_path import spray_tool_path
from .coating import error_image, field_image, simulate_coating
from .context import Image, TaskContext, Text
from .spray_path import interior_metrics

if TYPE_CHECKING:
    from ..scene import PlacementTask

PROGRAM_NAME = "SprayPath.mod"


def spray_path_spec(context: TaskContext):
    """The spec of the latest spray_path task before the running one (SceneError if there is none)."""
    for entry in reversed(context.scene.tasks[:context.index]):
        if entry.kind == "spray_path":
            return entry.spec
    raise SceneError(f"tasks.{context.index}.placement: tool_path 'from_spray_path' takes the gun path of an "
                     "earlier spray_path task; put a 'spray_path' task before this one")


def chain_tool_path(spec: PlacementTask, context: TaskContext):
    """The ToolPath (unrolled) of the latest spray_path task's SprayPath."""
    spray_path_spec(context)
    spray = context.results["spray_path"].handed_on
    return spray_tool_path(spray, n_poses=spec.tool_path.n_poses)


def coating_summary(metrics: dict) -> dict:
    """rmse_percent, max_percent and interior (rmse_percent, max_percent, band_mm) of a coating's metrics."""
    interior = metrics.get("interior") or {}
    return {"rmse_percent": metrics["rmse_percent"], "max_percent": metrics["max_percent"],
            "interior": {key: interior[key] for key in ("rmse_percent", "max_percent", "band_mm") if key in interior}}


def simulated(guns, context: TaskContext, visibility: bool, band_mm: float | None):
    """Heights (n_vertices,) and metrics (with interior) of a gun set."""
    heights, metrics = simulate_coating(guns, context, visibility)
    metrics["interior"] = interior_metrics(context.surface, heights, context.target, band_mm) if band_mm else {}
    return heights, metrics


def execute(spec: PlacementTask, context: TaskContext, robot, tool_path, best, prefix: str) -> tuple:
    """Time law, RAPID program and executed-coating check of the best placement `best` (an Evaluation
    with q) on tool_path. Returns (metrics, facts, outputs, times (n,) s of the stretched trajectory)."""
    from ..robot.execution import executed_path
    from ..robot.placement_chart import base_pose_in_workpiece, workpiece_pose
    from ..robot.rapid import spray_program_text
    from ..robot.time_law import stretch_time_law, stretched_spans

    execution, timer, say = spec.execution, context.timer, context.say
    law = stretch_time_law(best.q, tool_path.times, robot.max_speed)
    spans = stretched_spans(law, tool_path.arc_mm)
    say(f"  joint speeds: planned up to {law.ratio_planned.max():.3f} of the limits; {len(spans)} stretched "
        f"span{'s' if len(spans) != 1 else ''} add {law.added_s:.3f} s")
    for span in spans[:5]:
        say(f"    poses {span['poses'][0]}-{span['poses'][1]} (planned {span['planned_time_s'][0]:.2f}-"
            f"{span['planned_time_s'][1]:.2f} s): joint {span['joint']} at {span['ratio_planned_max']:.2f} x its "
            f"limit, +{span['added_s']:.3f} s")
    pose = workpiece_pose(best.x_used)
    metrics = {"joint_speed_ratio_max": float(law.ratio.max()), "joint_speed_ratio_planned_max": float(law.ratio_planned.max()),
               "time_stretch_s": law.added_s, "program_file": f"{prefix}/{PROGRAM_NAME}"}
    facts = {"time_law": {"planned_duration_s": float(law.planned[-1] - law.planned[0]),
                          "duration_s": float(law.times[-1] - law.times[0]), "added_s": law.added_s,
                          "stretched_moves": int(law.stretched.sum()), "spans": spans}}
    outputs = []
    header = [f"checked: joint speeds <= {law.ratio.max():.4f} of the limits (time law stretched by "
              f"{law.added_s:.3f} s)"]
    if execution.check:
        path_spec = spray_path_spec(context)
        band = (context.results["spray_path"].report.get("metrics", {}).get("interior") or {}).get("band_mm")
        spray = context.results["spray_path"].handed_on
        with timer.stage("planned coating", "the spray path as planned"):
            planned_heights, planned = simulated(path_guns(spray, path_spec.sample_mm), context,
                                                 path_spec.visibility, band)
        with timer.stage("executed coating", f"TCP path at {execution.controller_rate_hz:g} Hz"):
            executed = executed_path(robot, best.q, law.times, tool_path.impact_move,
                                     base_pose_in_workpiece(best.x_used), execution.controller_rate_hz)
            executed_heights, executed_metrics = simulated(executed.guns(), context, path_spec.visibility, band)
        metrics["planned"] = coating_summary(planned)
        metrics["executed"] = coating_summary(executed_metrics)
        difference = (executed_heights - planned_heights) / float(np.mean(context.target)) * 100.0
        metrics["executed_minus_planned_max_percent"] = float(np.abs(difference).max())
        # the same inside the boundary band (relative to the planned coating's mean there)
        inside = interior_metrics(context.surface, executed_heights, planned_heights, band) if band else {}
        metrics["executed_minus_planned_interior_max_percent"] = inside.get("max_percent")
        facts["execution"] = {"controller_rate_hz": execution.controller_rate_hz, "slices": len(executed.times),
                              "spraying_slices": int((executed.on_time > 0).sum()),
                              "spray_time_s": float(executed.on_time.sum()),
                              "planned_spray_time_s": float(planned["spray_time_s"])}
        say(f"  planned: rmse {planned['rmse_percent']:.3f} %, executed: rmse {executed_metrics['rmse_percent']:.3f} % "
            f"(difference up to {metrics['executed_minus_planned_max_percent']:.3f} % of the mean target)")
        header.append(f"executed coating (TCP at {execution.controller_rate_hz:g} Hz through the deposition model): "
                      f"rmse {executed_metrics['rmse_percent']:.3f} %, max {executed_metrics['max_percent']:.3f} % "
                      f"(planned {planned['rmse_percent']:.3f} %, {planned['max_percent']:.3f} %)")
        outputs += execution_images(context, prefix, planned_heights, executed_heights, executed_metrics, difference)
    text = spray_program_text(best.q, law.times, tool_path.impact_move, robot=robot, workpiece_pose=pose,
                              scene_name=context.scene.name, tool_name=execution.tool_name,
                              wobj_name=execution.wobj_name, gun_signal=execution.gun_signal,
                              zone=execution.zone, header=header)
    outputs.insert(0, Text(metrics["program_file"], text))
    return metrics, facts, outputs, law.times


def execution_images(context: TaskContext, prefix: str, planned, executed, executed_metrics: dict,
                     difference: np.ndarray) -> list[Image]:
    """The executed coating's error map (as the coating tasks draw it) and the map of executed minus
    planned coating (% of the mean target)."""
    if not context.scene.output.images:
        return []
    images = [error_image(f"{prefix}/executed_coating_error.png", context,
                          relative_error_percent(executed, context.target),
                          title=f"{context.scene.name}: executed program, coating error  rmse "
                                f"{executed_metrics['rmse_percent']:.3f} %  max {executed_metrics['max_percent']:.3f} %")]
    images.append(field_image(f"{prefix}/executed_minus_planned.png", context, difference,
                              title=f"{context.scene.name}: executed minus planned coating "
                                    f"(max |difference| {np.abs(difference).max():.3f} %)",
                              colorbar_label="executed - planned, relative to mean target [%]",
                              cmap="RdBu_r", symmetric=True))
    return images
