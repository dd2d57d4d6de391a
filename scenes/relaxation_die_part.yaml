name: relaxation_die_part
description: >
  Relaxation of the workpiece position (thesis Sec. 5.8) on a part it was not tuned on: the deep-drawing
  die part (340 x 140 x 60 mm) under a zigzag raster 200 mm above it (lines along x, 20 mm pitch,
  300 mm/s, 1,000 tool poses), B-spline joint path with 100 control points, 333 / 100 quadrature points,
  the thesis's weights; the mean workpiece pose is checked against the rigid placement problem.
random_seed: 0
workpiece: {shape: die_part, edge_mm: 6}
target: {kind: constant, thickness_mm: 0.02}     # not used by the relaxation task
tasks:
  - relaxation:
      mode: workpiece
      tool_path: {n_poses: 1000, standoff_mm: 200, pitch_mm: 20, speed_mm_s: 300}
      control_points: 100
      quadrature_points: 333
      collision_points: 100
      max_evaluations: 300
