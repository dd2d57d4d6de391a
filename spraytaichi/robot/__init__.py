"""Robot cell: IRB 4600 kinematics, pybullet collision world, tool path -> joint path, RAPID text.

Only this package imports pybullet, and only in `world.py`; `RobotWorld` and `convex_parts` are loaded
on first use, so kinematics-only users (e.g. worker processes that only run IK) do not start it.
Writing the RAPID module to a file is `spraytaichi.io.rapid.write_rapid_module`."""

from spraytaichi.robot.joint_path import JointPath, solve_joint_path, van_der_corput_order
from spraytaichi.robot.kinematics import RobotModel, check_poses, irb4600, spray_tcp_poses
from spraytaichi.robot.rapid import rapid_module_text, spray_program_text
from spraytaichi.robot.urdf import collision_solids, sphere_cover, sphere_cover_at_configuration, urdf_text, write_urdf

__all__ = ["JointPath", "RobotModel", "RobotWorld", "check_poses", "collision_solids", "convex_parts", "irb4600",
           "rapid_module_text", "solve_joint_path", "spray_program_text", "sphere_cover", "sphere_cover_at_configuration", "spray_tcp_poses",
           "urdf_text", "van_der_corput_order", "write_urdf"]


def __getattr__(name):
    if name in ("RobotWorld", "convex_parts"):
        from spraytaichi.robot import world

        return getattr(world, name)
    raise AttributeError(f"module 'spraytaichi.robot' has no attribute {name!r}")
