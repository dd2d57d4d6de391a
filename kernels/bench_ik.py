"""Kernel speed test: closed-form inverse kinematics of the IRB 4600 (all 8 branches) for 100,000 poses.

Ours: `RobotModel.ik`, vectorised numpy. Reference: pybullet's numeric IK (calculateInverseKinematics,
damped least squares, one solution per call) on the URDF of the same arm. pybullet is timed on a
smaller batch (`--reference-poses`, default 1,000) and scaled per pose to 100,000; the row says so.
Bar (issue 5): 100,000 poses in under 0.5 s on 2 cores. Also reports the ik -> fk error of every branch.
Also times the tool path -> joint path step on the small hood (3,720 poses): IK + branch tracking, and
the collision check of the joint path (capsule culling + pybullet) against pybullet queried at every pose.
Runs on the CPU only (no Taichi kernel); `--arch` is accepted for symmetry with the other tests.

    python kernels/bench_ik.py [--repeats N] [--json F] [--poses N] [--reference-poses N]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from common import print_table, time_call, write_results


def run(repeats: int = 5, n_poses: int = 100_000, n_reference: int = 1_000, seed: int = 0) -> list[dict]:
    import pybullet

    from spraytaichi.robot.kinematics import irb4600
    from spraytaichi.robot.rotations import quaternion_xyzw
    from spraytaichi.robot.urdf import write_urdf

    robot = irb4600()
    rng = np.random.default_rng(seed)
    q = rng.uniform(robot.lower, robot.upper, (n_poses, 6))
    poses = robot.fk(q)
    ours = time_call(lambda: robot.ik(poses), repeats)
    solutions = robot.ik(poses)
    valid = ~np.isnan(solutions).any(axis=2)
    back = robot.fk(np.where(valid[..., None], solutions, 0.0))
    error = np.abs(back - poses[:, None])[valid].max()

    client = pybullet.connect(pybullet.DIRECT)
    try:
        urdf = write_urdf(robot)
        body = pybullet.loadURDF(str(urdf), useFixedBase=True, physicsClientId=client)
        subset = poses[:n_reference]
        targets = [(T[:3, 3].tolist(), quaternion_xyzw(T[:3, :3])) for T in subset]
        lower, upper = robot.lower.tolist(), robot.upper.tolist()
        ranges = (robot.upper - robot.lower).tolist()

        def reference():
            return [pybullet.calculateInverseKinematics(body, 5, p, o, lowerLimits=lower, upperLimits=upper,
                                                        jointRanges=ranges, restPoses=[0.0] * 6,
                                                        physicsClientId=client) for p, o in targets]

        timing = time_call(reference, max(1, repeats // 2))
        answers = np.array(reference())
        reference_error = np.abs(robot.fk(answers)[:, :3, 3] - subset[:, :3, 3]).max(axis=1)
    finally:
        pybullet.disconnect(physicsClientId=client)
    scale = n_poses / n_reference
    scaled = {key: value * scale for key, value in timing.items() if key != "runs_s"}
    scaled["runs_s"] = [value * scale for value in timing["runs_s"]]
    return [{
        "kernel": "ik IRB 4600, 8 branches (numpy)", "size": f"{n_poses:,} poses", "taichi": ours,
        "reference_name": f"pybullet IK x{scale:g}", "reference": scaled, "ratio": ours["median_s"] / scaled["median_s"],
        "ik_fk_max_error": float(error), "branches_per_pose": float(valid.sum(axis=1).mean()),
        "reference_note": f"pybullet calculateInverseKinematics timed on {n_reference} poses, scaled per pose",
        "reference_position_error_median_m": float(np.median(reference_error)),
        "reference_position_error_max_m": float(reference_error.max()),
        "bar_s": 0.5, "meets_bar": bool(ours["median_s"] < 0.5),
    }]


def run_joint_path(repeats: int = 5, seed: int = 0) -> list[dict]:
    """Tool path -> joint path on the small hood (780 x 850 x 100 mm): a 62 x 60 = 3,720-pose raster
    0.2 m above the panel, the panel 1.4 m in front of the robot at 0.35 m; IK + branch tracking alone,
    and with the capsule-culled pybullet collision check (RobotWorld.first_collision) against pybullet's
    plain per-pose query (RobotWorld.collides on every pose)."""
    from spraytaichi.robot.joint_path import solve_joint_path, van_der_corput_order
    from spraytaichi.robot.kinematics import irb4600, spray_tcp_poses
    from spraytaichi.robot.world import RobotWorld
    from spraytaichi.surface.mesh import Surface
    from spraytaichi.surface.shapes import make_shape

    robot = irb4600()
    hood = make_shape("hood_small", edge_mm=10)
    pose = np.eye(4)
    pose[:3, 3] = [1.4, 0.0, 0.35]
    xs, ys = np.linspace(-0.39, 0.39, 60), np.linspace(-0.42, 0.42, 62)
    top = hood.vertices[:, 2].max() / 1000.0
    points = np.array([(x, y, top + 0.2) for i, y in enumerate(ys) for x in (xs if i % 2 == 0 else xs[::-1])])
    tcp = spray_tcp_poses(points + pose[:3, 3], np.tile([0.0, 0.0, -1.0], (len(points), 1)))
    tracking = time_call(lambda: solve_joint_path(robot, tcp), repeats)
    with RobotWorld(robot, Surface(hood.vertices, hood.faces), pose) as world:
        path = solve_joint_path(robot, tcp, collision=world)
        order = van_der_corput_order(len(tcp))
        culled = time_call(lambda: world.first_collision(path.q, order), repeats)
        plain = time_call(lambda: [world.collides(q) for q in path.q], max(1, repeats // 2))
        feasible, parts = path.feasible, world.n_parts
    size = f"{len(tcp):,} poses"
    return [
        {"kernel": "joint path: IK + tracking", "size": size, "taichi": tracking, "reference_name": "-",
         "reference": None, "ratio": None},
        {"kernel": "joint path: collision check", "size": size, "taichi": culled, "reference_name": "pybullet per pose",
         "reference": plain, "ratio": culled["median_s"] / plain["median_s"], "feasible": bool(feasible),
         "workpiece_parts": int(parts), "hood_triangles": int(len(hood.faces))},
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--arch", default=None, choices=["cpu", "cuda"], help="ignored (numpy on the CPU)")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs after the warm-up call")
    parser.add_argument("--json", default=None, help="also write the results to this JSON file")
    parser.add_argument("--poses", type=int, default=100_000)
    parser.add_argument("--reference-poses", type=int, default=1_000)
    args = parser.parse_args()
    start = time.perf_counter()
    rows = run(args.repeats, args.poses, args.reference_poses) + run_joint_path(args.repeats)
    for row in rows:
        row["arch"] = "numpy"
    print_table(rows)
    row = rows[0]
    print(f"ik -> fk max error {row['ik_fk_max_error']:.2e}, {row['branches_per_pose']:.2f} branches per pose; "
          f"pybullet IK position error median {row['reference_position_error_median_m']:.2e} m, "
          f"max {row['reference_position_error_max_m']:.2e} m ({row['reference_note']}); "
          f"bar 0.5 s: {'met' if row['meets_bar'] else 'MISSED'}  [{time.perf_counter() - start:.1f} s]")
    write_results(args.json, rows)


if __name__ == "__main__":
    main()
