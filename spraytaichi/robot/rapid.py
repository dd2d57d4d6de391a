"""ABB RAPID export of a joint path: a module that replays it with MoveAbsJ.

Layout of the module (angles in degrees, as RAPID's jointtarget wants them):

    MODULE SprayPath
      CONST jointtarget path{n} := [[[q1,..,q6],[9E9,9E9,9E9,9E9,9E9,9E9]], ...];
      CONST num segment_time{n} := [0, t2 - t1, ..., tn - tn-1];
      PROC main()
        MoveAbsJ path{1}, v100, fine, tool0;                      ! approach the first pose slowly
        FOR i FROM 2 TO n - 1 DO
          MoveAbsJ path{i}, vmax \\T:=segment_time{i}, z1, tool0;
        ENDFOR
        MoveAbsJ path{n}, vmax \\T:=segment_time{n}, fine, tool0;   ! stop exactly on the last target
      ENDPROC
    ENDMODULE

Speeds: each segment i-1 -> i gets the speed option \\T (its movement time in seconds, written after the
speeddata as RAPID requires) equal to the difference of the time stamps (at least 1 ms), so the
controller replays the path's own timing; \\T overrides the speeddata (vmax is only a placeholder).
The zone (default z1, 1 mm fly-by) keeps the motion continuous; the last target is reached with
`fine`. The joint sign conventions are those of RobotModel (DESIGN.md's joint table), assumed to match
the controller's axes.

Plain text generation, written by hand: `rapid_module_text` returns the module as a string;
`spraytaichi.io.rapid.write_rapid_module` writes it to a file.
"""

from __future__ import annotations

import re

import numpy as np

from spraytaichi.errors import RobotError

EXTERNAL_AXES = "[9E9,9E9,9E9,9E9,9E9,9E9]"
ZONES = ("fine", "z0", "z1", "z5", "z10", "z15", "z20", "z30", "z40", "z50", "z60", "z80", "z100", "z150", "z200")
# RAPID identifiers: a letter, then letters, digits or underscores, at most 32 characters
IDENTIFIER = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,31}$")
# RAPID's MoveAbsJ \T must be positive; shorter segments are written with this time
MIN_SEGMENT_S = 0.001


def _check(q, times, module_name, zone, tool, robot):
    q = np.asarray(q, dtype=float)
    times = np.asarray(times, dtype=float)
    if q.ndim != 2 or q.shape[1] != 6 or len(q) == 0:
        raise RobotError(f"q must have shape (n, 6) with n >= 1, got {q.shape}")
    if times.shape != (len(q),):
        raise RobotError(f"times must have shape ({len(q)},) like q, got {times.shape}")
    if not (np.isfinite(q).all() and np.isfinite(times).all()):
        raise RobotError("q and times must be finite")
    if len(times) > 1 and (np.diff(times) <= 0).any():
        index = int(np.argmax(np.diff(times) <= 0)) + 1
        raise RobotError(f"times must increase strictly: times[{index}] = {times[index]} <= times[{index - 1}]")
    if not IDENTIFIER.match(module_name):
        raise RobotError(f"module_name {module_name!r} is not a RAPID identifier (a letter, then letters, digits, _)")
    if not IDENTIFIER.match(tool):
        raise RobotError(f"tool {tool!r} is not a RAPID identifier")
    if zone not in ZONES:
        raise RobotError(f"zone must be one of {ZONES}, got {zone!r}")
    if robot is not None:
        bad = robot.limits_violated(q)
        if bad.any():
            raise RobotError(f"q[{int(np.argmax(bad))}] lies outside the joint limits of {robot.name}")
    return q, times


def rapid_module_text(q, times, *, module_name: str = "SprayPath", zone: str = "z1", tool: str = "tool0",
                      robot=None) -> str:
    """The RAPID module (str) replaying q (n, 6) rad at the time stamps times (n,) s (strictly increasing).

    zone: RAPID zonedata of the intermediate targets; tool: the tooldata name on the controller;
    robot: a RobotModel whose joint limits q must respect (optional). See the module docstring."""
    q, times = _check(q, times, module_name, zone, tool, robot)
    n = len(q)
    degrees = np.rad2deg(q)
    segment = np.concatenate([[0.0], np.maximum(np.diff(times), MIN_SEGMENT_S)])
    targets = ",\n    ".join("[[" + ",".join(f"{v:.6f}" for v in row) + "]," + EXTERNAL_AXES + "]" for row in degrees)
    durations = ",".join(f"{t:.6f}" for t in segment)
    lines = [
        f"MODULE {module_name}",
        f"  ! {n} joint targets, {times[-1] - times[0]:.3f} s, written by spraytaichi",
        f"  CONST jointtarget path{{{n}}} := [\n    {targets}];",
        f"  CONST num segment_time{{{n}}} := [{durations}];",
        "",
        "  PROC main()",
        "    MoveAbsJ path{1}, v100, fine, " + tool + ";",
    ]
    if n > 2:
        lines += [f"    FOR i FROM 2 TO {n - 1} DO",
                  f"      MoveAbsJ path{{i}}, vmax \\T:=segment_time{{i}}, {zone}, {tool};",
                  "    ENDFOR"]
    if n > 1:
        lines.append(f"    MoveAbsJ path{{{n}}}, vmax \\T:=segment_time{{{n}}}, fine, {tool};")
    lines += ["  ENDPROC", "ENDMODULE", ""]
    return "\n".join(lines)


# ------------------------------------------------------------------ spray program with gun switching
# An ABB spray program of a checked trajectory (`spray_program_text`):
#
#   MODULE CellPath
#     ! scene <name>: ... (what was checked)
#     PERS tooldata tSprayGun := [TRUE,[[x,y,z],[qw,qx,qy,qz]],[mass,[cog],[1,0,0,0],0,0,0]];
#     PERS wobjdata wobjPart := [FALSE,TRUE,"",[[x,y,z],[qw,qx,qy,qz]],[[0,0,0],[1,0,0,0]]];
#     VAR triggdata gunOn;
#     VAR triggdata gunOff;
#     CONST robtarget target{n} := [[[x,y,z],[qw,qx,qy,qz],[cf1,cf4,cf6,cfx],[9E9,...]], ...];
#     CONST num segment_time{n} := [0, dt2, ...];
#     CONST num switch{n} := [s1, ..., sn];      ! 1: gun on at this target, -1: off, 0: unchanged
#     PROC main()
#       SetDO doSpray, 0;
#       TriggIO gunOn, 0 \DOp:=doSpray, 1;     ! distance 0 from the end point of the move it rides on
#       TriggIO gunOff, 0 \DOp:=doSpray, 0;
#       ConfJ \On;
#       MoveJ target{1}, v100, fine, tSprayGun \WObj:=wobjPart;
#       (SetDO doSpray, 1; when the path starts spraying: the robot stands on a fine point there)
#       FOR i FROM 2 TO n - 1 DO
#         IF switch{i} = 1 THEN
#           TriggJ target{i}, vmax \T:=segment_time{i}, gunOn, z1, tSprayGun \WObj:=wobjPart;
#         ELSEIF switch{i} = -1 THEN
#           TriggJ target{i}, vmax \T:=segment_time{i}, gunOff, z1, tSprayGun \WObj:=wobjPart;
#         ELSE
#           MoveJ target{i}, vmax \T:=segment_time{i}, z1, tSprayGun \WObj:=wobjPart;
#         ENDIF
#       ENDFOR
#       TriggJ / MoveJ target{n}, vmax \T:=segment_time{n}, [gunOff,] fine, tSprayGun \WObj:=wobjPart;
#       SetDO doSpray, 0;
#     ENDPROC
#   ENDMODULE
#
# Joint moves (MoveJ / TriggJ) interpolate the axes linearly between the targets, the motion that was
# checked; the targets are robtargets in the workpiece object (TCP pose in mm and quaternion w, x, y,
# z, from forward kinematics of the joint targets), each with the confdata of its joint solution so
# that the controller takes that same solution: cf1, cf4, cf6 the quadrants floor(q / 90 deg) of axes
# 1, 4, 6 (turns of the wrist included) and cfx the configuration number 0..7 of ABB's table (wrist
# centre behind axis 1: +4, behind the lower arm: +2, axis 5 negative: +1). The triggers fire at the
# move's end point (the middle of its fly-by corner), so the gun switches without the robot stopping.
# The digital output itself is configured on the controller (EIO), not in the module.

TOOL_MASS_KG = 3.0  # an assumed mass of the spray gun, centre of gravity half way to the TCP


def quadrants(angles: np.ndarray) -> np.ndarray:
    """ABB's quadrant numbers floor(angle / 90 deg) (...) int of joint angles (...) rad."""
    return np.floor(np.asarray(angles, float) / (0.5 * np.pi) + 1e-12).astype(int)


def configuration_numbers(robot, q: np.ndarray) -> np.ndarray:
    """cfx (n,) int of joint configurations q (n, 6) rad of the ortho-parallel arm: 4 if the wrist centre
    lies behind axis 1, + 2 if it lies behind the lower arm (the joint 2 -> 3 line), + 1 if axis 5 is
    negative (ABB's configuration table)."""
    q = np.atleast_2d(np.asarray(q, float))
    flange = robot.fk(q)
    wrist = flange[:, :3, 3] - robot.c4 * flange[:, :3, 0]
    forward = np.cos(q[:, 0]) * wrist[:, 0] + np.sin(q[:, 0]) * wrist[:, 1]  # along the arm plane's x
    dx, dz = forward - robot.a1, wrist[:, 2] - robot.c1  # wrist centre relative to joint 2
    in_front_of_lower_arm = dx * np.cos(q[:, 1]) - dz * np.sin(q[:, 1])  # along Ry(q2) e_x
    return 4 * (forward < 0) + 2 * (in_front_of_lower_arm < 0) + (q[:, 4] < 0)


def confdata(robot, q: np.ndarray) -> np.ndarray:
    """[cf1, cf4, cf6, cfx] (n, 4) int of joint configurations q (n, 6) rad."""
    q = np.atleast_2d(np.asarray(q, float))
    return np.column_stack([quadrants(q[:, 0]), quadrants(q[:, 3]), quadrants(q[:, 5]),
                            configuration_numbers(robot, q)])


def pose_text(T: np.ndarray) -> str:
    """A RAPID pose [[x,y,z],[qw,qx,qy,qz]] (mm) of a rigid transform T (4, 4) m."""
    from .rotations import quaternion_wxyz

    x, y, z = 1e3 * T[:3, 3]
    quaternion = quaternion_wxyz(T[:3, :3])
    return f"[[{x:.3f},{y:.3f},{z:.3f}],[" + ",".join(f"{v:.8f}" for v in quaternion) + "]]"


def tooldata_text(name: str, tool: np.ndarray) -> str:
    """PERS tooldata of the gun held by the robot: its TCP frame (flange -> TCP tool (4, 4) m) and an
    assumed load of TOOL_MASS_KG with the centre of gravity half way to the TCP."""
    cog = 0.5e3 * tool[:3, 3]
    return (f"PERS tooldata {name} := [TRUE,{pose_text(tool)},"
            f"[{TOOL_MASS_KG:g},[{cog[0]:.1f},{cog[1]:.1f},{cog[2]:.1f}],[1,0,0,0],0,0,0]];")


def wobjdata_text(name: str, workpiece_pose: np.ndarray) -> str:
    """PERS wobjdata of a fixed workpiece: user frame = the workpiece frame in the robot base frame
    (workpiece_pose (4, 4) m, M_T_P; the world frame taken as the base frame), object frame identity."""
    return f'PERS wobjdata {name} := [FALSE,TRUE,"",{pose_text(workpiece_pose)},[[0,0,0],[1,0,0,0]]];'


def switch_values(impact_move: np.ndarray) -> np.ndarray:
    """(n,) int per target for impact_move (n - 1,): 1 where the gun goes on (the next move sprays, the
    previous did not), -1 where it goes off (the previous move sprayed, the next does not), else 0."""
    impact = np.asarray(impact_move, bool)
    before = np.r_[False, impact]  # the move arriving at target i sprays
    after = np.r_[impact, False]  # the move leaving target i sprays
    return np.where(after & ~before, 1, np.where(before & ~after, -1, 0))


def spray_program_text(q, times, impact_move, *, robot, workpiece_pose: np.ndarray, scene_name: str,
                       module_name: str = "CellPath", tool_name: str = "tSprayGun", wobj_name: str = "wobjPart",
                       gun_signal: str = "doSpray", zone: str = "z1", header: list[str] | None = None) -> str:
    """The spray program (str) of q (n, 6) rad at times (n,) s with the gun on during the moves where
    impact_move (n - 1,) is True; robot: the RobotModel (tool, joint limits); workpiece_pose (4, 4) m:
    M_T_P of the placement; header: extra comment lines (what was checked). See the comment above."""
    q, times = _check(q, times, module_name, zone, tool_name, robot)
    for label, identifier in (("wobj_name", wobj_name), ("gun_signal", gun_signal)):
        if not IDENTIFIER.match(identifier):
            raise RobotError(f"{label} {identifier!r} is not a RAPID identifier")
    impact = np.asarray(impact_move, bool)
    if impact.shape != (len(q) - 1,):
        raise RobotError(f"impact_move must have shape ({len(q) - 1},) (one flag per move), got {impact.shape}")
    n = len(q)
    switch = switch_values(impact)
    in_object = np.linalg.inv(workpiece_pose) @ robot.tcp_fk(q)  # P_T_TCP (n, 4, 4)
    conf = confdata(robot, q)
    targets = ",\n    ".join(f"[{pose_text(T)[1:-1]},[{','.join(str(c) for c in cf)}],{EXTERNAL_AXES}]"
                             for T, cf in zip(in_object, conf))
    segment = np.concatenate([[0.0], np.maximum(np.diff(times), MIN_SEGMENT_S)])
    motion = f"\\WObj:={wobj_name}"
    lines = [f"MODULE {module_name}",
             f"  ! scene {scene_name}: spray program written by spraytaichi",
             f"  ! {n} robtargets in {wobj_name}, {times[-1] - times[0]:.3f} s, gun output {gun_signal} "
             f"switched {int((switch == 1).sum())} times on and {int((switch == -1).sum())} times off"]
    lines += [f"  ! {line}" for line in (header or [])]
    lines += [f"  {tooldata_text(tool_name, robot.tool)}",
              f"  {wobjdata_text(wobj_name, workpiece_pose)}",
              "  VAR triggdata gunOn;",
              "  VAR triggdata gunOff;",
              f"  CONST robtarget target{{{n}}} := [\n    {targets}];",
              f"  CONST num segment_time{{{n}}} := [{','.join(f'{t:.6f}' for t in segment)}];",
              f"  CONST num switch{{{n}}} := [{','.join(str(int(s)) for s in switch)}];",
              "",
              "  PROC main()",
              f"    SetDO {gun_signal}, 0;",
              f"    TriggIO gunOn, 0 \\DOp:={gun_signal}, 1;",
              f"    TriggIO gunOff, 0 \\DOp:={gun_signal}, 0;",
              "    ConfJ \\On;",
              f"    MoveJ target{{1}}, v100, fine, {tool_name} {motion};"]
    if switch[0] == 1:
        lines.append(f"    SetDO {gun_signal}, 1;")
    if n > 2:
        lines += [f"    FOR i FROM 2 TO {n - 1} DO",
                  "      IF switch{i} = 1 THEN",
                  f"        TriggJ target{{i}}, vmax \\T:=segment_time{{i}}, gunOn, {zone}, {tool_name} {motion};",
                  "      ELSEIF switch{i} = -1 THEN",
                  f"        TriggJ target{{i}}, vmax \\T:=segment_time{{i}}, gunOff, {zone}, {tool_name} {motion};",
                  "      ELSE",
                  f"        MoveJ target{{i}}, vmax \\T:=segment_time{{i}}, {zone}, {tool_name} {motion};",
                  "      ENDIF",
                  "    ENDFOR"]
    if n > 1:
        trigger = "gunOff, " if switch[-1] == -1 else ""
        move = "TriggJ" if trigger else "MoveJ"
        lines.append(f"    {move} target{{{n}}}, vmax \\T:=segment_time{{{n}}}, {trigger}fine, {tool_name} {motion};")
    lines += [f"    SetDO {gun_signal}, 0;", "  ENDPROC", "ENDMODULE", ""]
    return "\n".join(lines)
