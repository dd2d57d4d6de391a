name: relaxation_hood_small
description: >
  Thesis Sec. 5.8.3: relaxation of the workpiece position for the small hood panel (780 x 850 x 100 mm)
  and an ABB IRB 4600 with a spray gun. The tool path is the placement scene's (a zigzag raster 200 mm
  above the panel, lines along x, 50 mm pitch, 500 mm/s, re-sampled to 3,714 tool poses); the joint path
  is a cubic B-spline with 371 control points, the objective a Riemann sum at 1,238 quadrature points
  (371 for the collision term), with the thesis's weights (0.1, 1e-3, 0.1, 1, 1e6, 0.01). Initial path:
  the best of 225 constant configurations on a grid over joints 4, 5, 6. The mean workpiece pose is then
  checked against the rigid placement problem (compare: CMA-ES 4.281312 in placement_hood_small).
random_seed: 0
workpiece: {shape: hood_small, edge_mm: 25}
target: {kind: constant, thickness_mm: 0.02}     # not used by the relaxation task
tasks:
  - relaxation:
      mode: workpiece
      tool_path: {n_poses: 3714, standoff_mm: 200, pitch_mm: 50, speed_mm_s: 500}
      control_points: 371
      quadrature_points: 1238
      collision_points: 371
      wrist_grid: [5, 9, 5]
      max_evaluations: 300
