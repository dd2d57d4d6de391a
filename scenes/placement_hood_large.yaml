name: placement_hood_large
description: >
  Thesis Table 5.2: workpiece placement for the large hood panel (1200 x 1300 x 154 mm) in front of an
  ABB IRB 4600 with a spray gun, every method of Sec. 5.5-5.7. Tool path: a zigzag raster 200 mm above
  the panel (lines along x, 75 mm pitch, 500 mm/s) re-sampled to the thesis's 3,714 tool poses.
random_seed: 0
workpiece: {shape: hood_large, edge_mm: 30}
target: {kind: constant, thickness_mm: 0.02}     # not used by the placement task
tasks:
  - placement:
      tool_path: {n_poses: 3714, standoff_mm: 200, pitch_mm: 75, speed_mm_s: 500}
      reduction: obstacle_aware
      grid: [36, 36, 30]
      healpix_nside: 2
      methods: [regular_sampling, lhs, mo_cma_es_rs, mo_cma_es_lhs, cma_es, mu_plus_lambda, nelder_mead,
                gradient_fd, gradient_rs]
      budgets: {lhs_samples: 5000, cma_max_evaluations: 9000, cma_design_samples: 3000, cma_starts: 12,
                cma_first_round: 120, es_mu: 25, es_lambda: 50, es_generations: 50,
                nelder_mead_max_evaluations: 1500, gradient_max_iterations: 50, mo_kernels: 25, mo_iterations: 50}
      start_step_mm: 50
      start_step_deg: 5
