"""Writes scenes/data/cad_panel.obj and scenes/data/bent_gun.txt once; prints the scenes' seed polyline.

cad_panel.obj: the wavy panel of spraytaichi.surface.panels tessellated as a CAD export does it
(`cad_panel`: long thin triangles, density varying by ~8), scaled by SCALE in all three axes: a
480 x 360 mm panel with waves 160-400 mm long and 5-12 mm high (the 240 x 180 mm original turns the
surface normal at up to ~0.03 rad/mm, which no wrist follows at spray speeds), in mm.
bent_gun.txt: the flange -> TCP transform (m) of a bent spray gun: a 150 mm barrel along the flange x
axis, then a 120 mm nozzle bent 30 deg towards flange -z; the TCP x axis is the spray direction, so
the spray axis is not the joint-6 axis and the gun's roll about it changes the arm's configuration.

Run from the repository root: PYTHONPATH=$PWD python scenes/data/make_cad_panel.py
"""

from pathlib import Path

import numpy as np

from spraytaichi.surface.panels import cad_panel, lower_edge_polyline

SCALE = 2.0
BEND_DEG = 30.0

if __name__ == "__main__":
    folder = Path(__file__).parent
    vertices, faces = cad_panel()
    vertices = SCALE * vertices
    lines = [f"# spraytaichi cad_panel(seed=0) scaled by {SCALE:g}: wavy panel 480 x 360 mm, CAD-style tessellation, mm"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    (folder / "cad_panel.obj").write_text("\n".join(lines) + "\n")
    bend = np.radians(BEND_DEG)
    rotation = np.array([[np.cos(bend), 0.0, np.sin(bend)], [0.0, 1.0, 0.0], [-np.sin(bend), 0.0, np.cos(bend)]])
    tool = np.eye(4)
    tool[:3, :3] = rotation
    tool[:3, 3] = np.array([0.150, 0.0, 0.0]) + rotation @ np.array([0.120, 0.0, 0.0])
    np.savetxt(folder / "bent_gun.txt", tool, fmt="%.9f",
               header="flange -> TCP (m) of a bent spray gun: 150 mm barrel, 120 mm nozzle bent 30 deg; TCP x = spray")
    # the seed polyline of the scenes (the lower edge), printed for pasting into a scene file
    print([[round(float(SCALE * c), 3) for c in point] for point in lower_edge_polyline(step_mm=5.0)])
