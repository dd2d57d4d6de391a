name: relaxation_hood_separate
description: >
  Thesis Sec. 5.9.2: separate manipulator path optimisation for the small hood panel. The workpiece stays
  at the pose optimised by the combined relaxation (relaxation_hood_combined, Sec. 5.9.1: the pose found
  there, rounded), the joint path is reset to the best constant configuration and fitted to the tool
  path (lambda_a,r = 1000, lambda_a,t = 0.01). The coating of the given path and of the result is
  simulated (Fig. 5.13).
random_seed: 0
workpiece: {shape: hood_small, edge_mm: 25}
target: {kind: constant, thickness_mm: 0.02}     # not used by the relaxation task
tasks:
  - relaxation:
      mode: path_following
      workpiece_pose: {xyz_m: [1.71685, -0.00123, 0.53600], rpy_deg: [-0.2237, -32.8077, 0.1700]}
      tool_path: {n_poses: 3714, standoff_mm: 200, pitch_mm: 50, speed_mm_s: 500}
      control_points: 371
      quadrature_points: 1238
      collision_points: 371
      wrist_grid: [5, 9, 5]
      max_evaluations: 300
      coating_check: true
