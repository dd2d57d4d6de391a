name: relaxation_die_coating
description: >
  Thesis Sec. 5.9.3 on a part nothing was tuned on: the deep-drawing die part (340 x 140 x 60 mm) under
  the zigzag raster of relaxation_die_combined (200 mm above it, lines along x, 20 mm pitch, 300 mm/s,
  1,000 tool poses), the workpiece at the pose that run found (rounded), the spray-direction distance
  (Fig. 5.21). The Sec. 5.9.2 fit there (100 control points, 333 / 100 quadrature points), the time line
  alone, then the joint path and the rate together against a constant 0.02 mm target on the interior.
random_seed: 0
workpiece: {shape: die_part, edge_mm: 6}
target: {kind: constant, thickness_mm: 0.02}
tasks:
  - relaxation:
      mode: coating
      rotation_distance: spray_direction
      workpiece_pose: {xyz_m: [1.799, -0.007, 0.178], rpy_deg: [-3.6, -35.5, 5.8]}
      tool_path: {n_poses: 1000, standoff_mm: 200, pitch_mm: 20, speed_mm_s: 300}
      control_points: 100
      quadrature_points: 333
      collision_points: 100
      max_evaluations: 300
      coating_max_evaluations: 1000
