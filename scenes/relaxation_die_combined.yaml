name: relaxation_die_combined
description: >
  Thesis Sec. 5.9.1 with the spray-direction distance (Fig. 5.21) on a part nothing was tuned on: the
  deep-drawing die part (340 x 140 x 60 mm) under a zigzag raster 200 mm above it (lines along x, 20 mm
  pitch, 300 mm/s, 1,000 tool poses), B-spline joint path with 100 control points, 333 / 100 quadrature
  points; the workpiece pose starts at the base frame's identity and is optimised with the path (variable
  scaling 80 mm and 0.5 rad), only the spray direction's deviation is penalised (the gun's turn about its
  axis is free). The coating of the given raster and of the result is simulated.
random_seed: 0
workpiece: {shape: die_part, edge_mm: 6}
target: {kind: constant, thickness_mm: 0.02}     # not used by the relaxation task
tasks:
  - relaxation:
      mode: combined
      rotation_distance: spray_direction
      tool_path: {n_poses: 1000, standoff_mm: 200, pitch_mm: 20, speed_mm_s: 300}
      control_points: 100
      quadrature_points: 333
      collision_points: 100
      max_evaluations: 300
      coating_check: true
