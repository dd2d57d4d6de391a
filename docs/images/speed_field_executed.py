"""The CAD panel's interval paths as a speed-limited robot would run them (docs/robot_chain.md, the
interval method's speed field from the robot).

Run the scene first, then this script, from the repository root:
    PYTHONPATH=$PWD python -m spraytaichi run scenes/cell_cad_panel_speed_field.yaml --out /tmp/sf
    PYTHONPATH=$PWD python docs/images/speed_field_executed.py /tmp/sf
For task 2 (user limits) and task 3 (the robot's speed field) it reads path.csv, finds the IRB 4600's
gun speed limit along that path at the scene's placement, caps the path's speed by it (a rough stand-in
for the time law) and prints the coating (no visibility test) as planned and capped, whole part and at
least 33.2 mm inside the rim. Writes nothing.
"""

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from spraytaichi.compute.device import ensure_init
from spraytaichi.deposition.coating import coating_heights, influence_pairs, sample_points_at_vertices
from spraytaichi.deposition.metrics import coating_metrics
from spraytaichi.paths import interval as planner
from spraytaichi.paths.spray_path import SprayPath, path_guns
from spraytaichi.paths.tool_path import roll_about_spray_axis, spray_tool_path
from spraytaichi.progress import StageTimer
from spraytaichi.robot import irb4600
from spraytaichi.robot.speed_limits import path_speed_limits
from spraytaichi.runner import load_scene, prepare_workpiece
from spraytaichi.tasks.relaxation import pose_matrix

SCENE = Path(__file__).resolve().parents[2] / "scenes" / "cell_cad_panel_speed_field.yaml"
BAND_MM = 33.2  # the footprint radius at the cover's mean stand-off, as the scene reports it


def read_path(csv: Path) -> SprayPath:
    """A SprayPath from a spray_path task's path.csv."""
    p = np.genfromtxt(csv, delimiter=",", names=True)
    return SprayPath(points=np.c_[p["surface_x_mm"], p["surface_y_mm"], p["surface_z_mm"]],
                     gun_position=np.c_[p["gun_x_mm"], p["gun_y_mm"], p["gun_z_mm"]],
                     gun_direction=np.c_[p["dir_x"], p["dir_y"], p["dir_z"]], distance=p["distance_mm"],
                     speed=p["speed_mm_s"], impact_move=p["impact_to_next"][:-1] > 0,
                     segment=p["segment"].astype(np.int64), interval=p["interval_mm"],
                     time_density=p["time_density_s_mm2"])


def capped(spray: SprayPath, robot, field) -> tuple[SprayPath, float]:
    """The path with its speed capped by the robot's limit along it, and the share of points capped."""
    tool_path = spray_tool_path(spray, n_poses=field.n_poses)
    pose = pose_matrix(field.workpiece_pose.xyz_m, field.workpiece_pose.rpy_deg)
    limits = path_speed_limits(robot, pose[None] @ roll_about_spray_axis(tool_path.poses, np.radians(field.roll_deg)),
                               tool_path.arc_mm)
    surface_path = SimpleNamespace(points=spray.points, spray_weight=np.ones(len(spray)))
    cap = planner.path_speed_limit(surface_path, spray, tool_path.arc_mm, limits.speed_mm_s)
    run = SprayPath(**{**spray.__dict__, "speed": np.minimum(spray.speed, cap)})
    return run, float((cap < 0.999 * spray.speed).mean())


def main(results: Path) -> None:
    ensure_init()
    scene, base = load_scene(SCENE)
    surface, gun, target = prepare_workpiece(scene, base, scene.random_seed, StageTimer(quiet=True))
    samples = sample_points_at_vertices(surface)
    inside = planner.distance_to_boundary(surface) >= BAND_MM
    field = scene.tasks[2].spray_path.speed_field
    robot = irb4600(tool=base / field.tool)

    def coating(spray: SprayPath) -> str:
        guns = path_guns(spray, 1.0)
        heights = coating_heights(gun, guns, samples, influence_pairs(surface.bvh, gun, guns, samples,
                                                                      visibility=False))
        whole = coating_metrics(heights, target, samples.areas)
        inner = coating_metrics(heights[inside], target[inside], samples.areas[inside])
        return (f"rmse {whole['rmse_percent']:.2f} % max {whole['max_percent']:.1f} %; inside "
                f"{inner['rmse_percent']:.2f} % / {inner['max_percent']:.2f} %")

    for task, label in ((2, "user limits"), (3, "robot speed field")):
        planned = read_path(results / f"0{task}_spray_path" / "path.csv")
        run, share = capped(planned, robot, field)
        print(f"task {task} {label}: planned {coating(planned)}")
        print(f"task {task} {label}: capped on {100 * share:.1f} % of its points: {coating(run)}")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
