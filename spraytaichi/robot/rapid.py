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
