name: relaxation_hood_coating_pose
description: >
  Thesis Sec. 5.9.3 with the workpiece pose free as well (coating_pose): the small hood panel with the
  workpiece at the pose of the combined relaxation (relaxation_hood_combined, Sec. 5.9.1), the joint path
  fitted to the tool path there (Sec. 5.9.2, as relaxation_hood_separate), then the rate ds/dt (a cubic
  B-spline with 371 control values in [0.1, 10]) optimised against the target coating on the interior
  (a band of one footprint radius, 66 mm, left out) with lambda_coat = 1e6 and lambda_alpha = 0.1, the
  coating evaluated at all 3,714 end-effector samples; then the joint path and the rate together (300
  L-BFGS-B evaluations in 3 runs, the pair list rebuilt between them, lambda_a,wt lowered to 1e-3 as in
  the thesis) with the pose derivative of F_coat. The target, 0.0116 mm, is the raster's own mean
  interior coating (its speed is not tuned to a thickness), so the error left is its non-uniformity.
random_seed: 0
workpiece: {shape: hood_small, edge_mm: 25}
target: {kind: constant, thickness_mm: 0.0116}
tasks:
  - relaxation:
      mode: coating
      workpiece_pose: {xyz_m: [1.71685, -0.00123, 0.53600], rpy_deg: [-0.2237, -32.8077, 0.1700]}
      tool_path: {n_poses: 3714, standoff_mm: 200, pitch_mm: 50, speed_mm_s: 500}
      control_points: 371
      quadrature_points: 1238
      collision_points: 371
      wrist_grid: [5, 9, 5]
      max_evaluations: 300
      coating_max_evaluations: 1000
      rate_bounds: [0.1, 10]
      coating_pose: true
