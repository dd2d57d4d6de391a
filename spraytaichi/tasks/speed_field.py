"""spray_path method interval: the gun speed field from the robot's joint-speed limits (end of thesis
Sec. 3.6.1, "within the range feasible for the gun manipulator"). Wiring only.

The first isotropic path, run with the cover's gun poses, becomes a tool path (paths.tool_path
spray_tool_path, turned by roll_deg about the spray axis); workpiece_pose M_T_P carries its TCP
frames into the robot base frame, and robot.speed_limits.path_speed_limits gives the largest gun speed
at each pose. paths.interval.path_speed_limit turns those into limits on the speed field at the path
points, and speed_field_from_limits clips the Eq. 3.8 speeds to [min, min(max, robot limit)] and
carries them to the vertices. Output: `<task>/speed_limits.csv`, one row per point of the first path.
"""

from __future__ import annotations

import math
import re
import time
from typing import TYPE_CHECKING

import numpy as np

from ..errors import RobotError, SceneError
from ..paths import interval as planner
from ..paths.tool_path import roll_about_spray_axis, spray_tool_path
from .context import Table, TaskContext

if TYPE_CHECKING:
    from ..scene import RobotSpeedField

SPEED_LIMITS_CSV_HEADER = ("surface_x_mm,surface_y_mm,surface_z_mm,on_surface,gun_arc_mm,eq38_speed_mm_s,"
                           "robot_limit_mm_s,speed_mm_s,robot_limited,limiting_joint")


def robot_pose_limits(field: RobotSpeedField, context: TaskContext, first_spray, where: str):
    """The tool path of first_spray and the robot's PathSpeedLimits along it (see the module docstring).
    A path the robot cannot follow is a SceneError naming the pose (index, workpiece and base frame)."""
    from ..robot import irb4600
    from ..robot.speed_limits import path_speed_limits
    from .relaxation import pose_matrix

    robot = irb4600(tool=None if field.tool is None else context.resolve(field.tool))
    tool_path = spray_tool_path(first_spray, n_poses=field.n_poses)
    workpiece = pose_matrix(field.workpiece_pose.xyz_m, field.workpiece_pose.rpy_deg)
    base_poses = workpiece[None] @ roll_about_spray_axis(tool_path.poses, math.radians(field.roll_deg))
    try:
        limits = path_speed_limits(robot, base_poses, tool_path.arc_mm)
    except RobotError as error:
        found = re.search(r"pose (\d+)", str(error))
        at = ""
        if found and int(found.group(1)) < len(base_poses):
            index = int(found.group(1))
            at = (f" (pose {index} of {len(base_poses)}: gun at {np.round(tool_path.positions[index], 1).tolist()} mm "
                  f"in the workpiece frame, {np.round(base_poses[index, :3, 3], 3).tolist()} m in the base frame)")
        raise SceneError(f"{where}: the first isotropic path is not feasible for the robot at workpiece_pose "
                         f"{{xyz_m: {list(field.workpiece_pose.xyz_m)}, rpy_deg: {list(field.workpiece_pose.rpy_deg)}}}"
                         f"{at}: {error}") from None
    return tool_path, limits


def impact_length_per_point(path) -> np.ndarray:
    """Half of each adjacent impact move's surface length at each path point (k,) mm."""
    length = np.linalg.norm(np.diff(path.points, axis=0), axis=1) * path.impact_move
    return 0.5 * (np.r_[0.0, length] + np.r_[length, 0.0])


def robot_speed_field(field: RobotSpeedField, context: TaskContext, first, first_spray, wanted: np.ndarray,
                      prefix: str, where: str, plan=None):
    """The speed field (n,) mm/s, facts for the report and the outputs (speed_limits.csv).

    first: the first isotropic SurfacePath (k points); first_spray: it with the cover's poses; wanted
    (k,): its Eq. 3.8 speeds in speed-field units (speed times spray weight). The facts are taken over
    the sprayed path on the part: the fraction of its length where the robot's limit lies below the
    range-clipped Eq. 3.8 speed, per limiting joint, and the lowest limit (field units: the surface
    point's speed), its joint and point."""
    started = time.perf_counter()
    tool_path, limits = robot_pose_limits(field, context, first_spray, where)
    upper = planner.path_speed_limit(first, first_spray, tool_path.arc_mm, limits.speed_mm_s)
    if field.envelope_radius_mm is None:
        speed = planner.speed_field_from_limits(first, wanted, context.surface.vertices, field.speed_range_mm_s,
                                                upper)
    else:
        speed = planner.enveloped_speed_field(first, wanted, context.surface, field.speed_range_mm_s, upper,
                                              field.envelope_radius_mm)
    speed, rounds = lowering_rounds(field, context, speed, plan, where)
    low, high = field.speed_range_mm_s
    by_range = np.clip(wanted, low, high)
    chosen = np.minimum(by_range, upper)
    limited = upper < by_range
    arc = planner.gun_arc_length(first_spray)
    nearest = np.clip(np.searchsorted(tool_path.arc_mm, arc), 0, len(tool_path.arc_mm) - 1)
    joint = limits.limiting_joint[nearest]
    # the robot's facts over the sprayed path on the part (the points the field is taken from)
    share = impact_length_per_point(first) * first.on_surface
    total = share.sum()
    on = np.flatnonzero(first.on_surface)
    lowest = on[int(np.argmin(upper[on]))]
    facts = {"robot": field.robot, "workpiece_pose": field.workpiece_pose.model_dump(), "roll_deg": field.roll_deg,
             "tool": field.tool, "tool_path_poses": len(tool_path.arc_mm), "speed_range_mm_s": [low, high],
             "robot_limited_fraction": float(share[limited].sum() / total) if total > 0 else 0.0,
             "robot_below_min_fraction": float(share[upper < low].sum() / total) if total > 0 else 0.0,
             "robot_limited_length_mm": float(share[limited].sum()),
             "limited_fraction_by_joint": {int(j): float(share[limited & (joint == j)].sum() / total)
                                           for j in np.unique(joint[limited])} if total > 0 else {},
             "lowest_limit_mm_s": float(upper[lowest]), "lowest_limit_joint": int(joint[lowest]),
             "lowest_limit_at_mm": first.points[lowest].round(2).tolist(),
             "robot_limit_median_mm_s": float(np.median(upper[on])),
             "eq38_speed_range_mm_s": [float(wanted[on].min()), float(wanted[on].max())],
             "envelope_radius_mm": field.envelope_radius_mm, "rounds": rounds,
             "seconds": time.perf_counter() - started}
    outputs = []
    if context.scene.output.csv:
        rows = np.column_stack([first.points, first.on_surface.astype(float), arc, wanted, upper, chosen,
                                limited.astype(float), joint.astype(float)])
        outputs.append(Table(f"{prefix}/speed_limits.csv", SPEED_LIMITS_CSV_HEADER, rows))
    return speed, facts, outputs


def path_limit(field: RobotSpeedField, context: TaskContext, path, spray, where: str) -> np.ndarray:
    """The robot's limits (k,) on the speed field at the points of path run as spray (field units)."""
    tool_path, limits = robot_pose_limits(field, context, spray, where)
    return planner.path_speed_limit(path, spray, tool_path.arc_mm, limits.speed_mm_s)


def over_limit(path, spray, upper: np.ndarray) -> dict:
    """Where the planned path asks more than the robot's limits upper (k,) (field units): the share of
    the sprayed length on the part, that length (mm), and the lowest ratio limit / planned speed."""
    planned = spray.speed * path.spray_weight
    over = path.on_surface & (planned > upper * (1.0 + 1e-9))
    share = impact_length_per_point(path) * path.on_surface
    total = share.sum()
    ratio = upper[path.on_surface] / planned[path.on_surface]
    return {"over_limit_fraction": float(share[over].sum() / total) if total > 0 else 0.0,
            "over_limit_length_mm": float(share[over].sum()),
            "lowest_limit_to_speed": float(ratio.min()) if len(ratio) else 1.0}


def lowering_rounds(field: RobotSpeedField, context: TaskContext, speed: np.ndarray, plan, where: str):
    """field.rounds times: plan the path from speed (n,), measure the robot's limits along it, and lower
    the field to its smooth envelope of them (or, without envelope_radius_mm, to the limits carried to
    the vertices). The field only goes down, so the rounds converge. Returns the field and a record per
    round (the share of the planned path over the limits before that round's lowering)."""
    if field.rounds == 0:
        return speed, []
    if plan is None:
        raise SceneError(f"{where}: rounds need the interval path planner")
    high = field.speed_range_mm_s[1]
    vertices = context.surface.vertices
    records = []
    for _ in range(field.rounds):
        path, spray = plan(speed)
        upper = path_limit(field, context, path, spray, where)
        records.append(over_limit(path, spray, upper))
        if field.envelope_radius_mm is None:
            lowered = planner.carry_to_vertices(path, np.minimum(upper, high), vertices)
        else:
            lowered = planner.limit_envelope(path, upper, context.surface, high, field.envelope_radius_mm)
        speed = np.minimum(speed, lowered)
        context.timer.say(f"  round {len(records)}: {100 * records[-1]['over_limit_fraction']:.1f} % of the path over "
                          f"the robot's limits; field lowered to {speed.min():.0f}..{speed.max():.0f} mm/s")
    return speed, records


def interval_planner(spec, context: TaskContext, vertex_guns, cover, standoff_mm: float):
    """speed field (n,) -> (SurfacePath, SprayPath): the interval method's path from a speed field, as
    spray_interval.interval_plan builds it (for the rounds)."""
    from .spray_interval import adapted_surface_path  # that module imports this one

    def plan(speed: np.ndarray):
        interval = planner.interval_from_speed(speed, vertex_guns.time_density)
        path, _, _ = adapted_surface_path(spec, context.surface, interval, context.gun, standoff_mm)
        return path, planner.speed_field_path(path, context.surface, vertex_guns, speed, cover)

    return plan


def final_path_check(field: RobotSpeedField, context: TaskContext, path, spray, where: str) -> dict:
    """over_limit of the planned path against the robot's limits measured along that path itself ({"note":
    why} where the robot cannot follow it: the check reports, it does not fail the task)."""
    try:
        return over_limit(path, spray, path_limit(field, context, path, spray, where))
    except SceneError as error:
        return {"over_limit_fraction": None, "note": str(error)}
