name: relaxation_hood_combined
description: >
  Thesis Sec. 5.9.1: combined manipulator path and placement optimisation for the small hood panel
  (780 x 850 x 100 mm) and an ABB IRB 4600 with a spray gun. Same set-up as relaxation_hood_small
  (3,714 tool poses, 371 control points, 1,238 / 371 quadrature points, the best of 225 constant
  configurations as initial path); the workpiece pose starts at the base frame's identity (the thesis's
  world reference frame) and is optimised with the path, variable scaling 80 (mm) and 0.5 (rad). The
  weights are Sec. 5.8.3's with lambda_a,r = 1000 (and lambda_a,t = 0.01). The optimised pose is also
  evaluated as a rigid placement (compare: CMA-ES 4.281312 in placement_hood_small).
random_seed: 0
workpiece: {shape: hood_small, edge_mm: 25}
target: {kind: constant, thickness_mm: 0.02}     # not used by the relaxation task
tasks:
  - relaxation:
      mode: combined
      rotation_distance: full
      pose_scaling: [80, 0.5]
      tool_path: {n_poses: 3714, standoff_mm: 200, pitch_mm: 50, speed_mm_s: 500}
      control_points: 371
      quadrature_points: 1238
      collision_points: 371
      wrist_grid: [5, 9, 5]
      max_evaluations: 300
      coating_check: true
