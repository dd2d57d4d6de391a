# Issue 15 part 1, the time law at work: scenes/cell_cad_panel.yaml at half the target (0.05 mm), so the
# velocity-adapted path runs at ~750 mm/s. Over the waves a gun along the cover's axes must then turn
# faster than the wrist can; the time law slows those moves down (report: time_law.spans, where and by
# how much), and the executed-coating check shows what that does to the coating. One gun roll (the
# best of the four in cell_cad_panel), the same small placement budgets.
name: cell_cad_panel_fast
random_seed: 0
workpiece: {mesh: data/cad_panel.obj, units: mm}
target: {kind: constant, thickness_mm: 0.05}
gun: {opening_angle_deg: 18.33, flow_mm3_s: 300, profile: gaussian, sticking: constant}
tasks:
  - cover:
      distance_mm: {desired: 100, min: 50, max: 130}
      weights: {error: 1, distance: 20, time: 20, regular: 0.008}
      spacing_mm: 10
  - spray_path:
      pattern: direction_parallel
      seed_curve: {polyline: [[-240.0, -180.0, 7.105], [-230.0, -180.0, 9.985], [-220.0, -180.0, 12.649], [-210.0, -180.0, 14.834], [-200.0, -180.0, 16.313], [-190.0, -180.0, 16.913], [-180.0, -180.0, 16.536], [-170.0, -180.0, 15.163], [-160.0, -180.0, 12.855], [-150.0, -180.0, 9.752], [-140.0, -180.0, 6.056], [-130.0, -180.0, 2.011], [-120.0, -180.0, -2.112], [-110.0, -180.0, -6.046], [-100.0, -180.0, -9.545], [-90.0, -180.0, -12.411], [-80.0, -180.0, -14.501], [-70.0, -180.0, -15.745], [-60.0, -180.0, -16.144], [-50.0, -180.0, -15.767], [-40.0, -180.0, -14.744], [-30.0, -180.0, -13.245], [-20.0, -180.0, -11.468], [-10.0, -180.0, -9.615], [0.0, -180.0, -7.877], [10.0, -180.0, -6.412], [20.0, -180.0, -5.336], [30.0, -180.0, -4.715], [40.0, -180.0, -4.564], [50.0, -180.0, -4.848], [60.0, -180.0, -5.492], [70.0, -180.0, -6.393], [80.0, -180.0, -7.436], [90.0, -180.0, -8.504], [100.0, -180.0, -9.498], [110.0, -180.0, -10.339], [120.0, -180.0, -10.985], [130.0, -180.0, -11.424], [140.0, -180.0, -11.678], [150.0, -180.0, -11.791], [160.0, -180.0, -11.825], [170.0, -180.0, -11.843], [180.0, -180.0, -11.901], [190.0, -180.0, -12.035], [200.0, -180.0, -12.255], [210.0, -180.0, -12.536], [220.0, -180.0, -12.826], [230.0, -180.0, -13.041], [240.0, -180.0, -13.082]]}
      spacing_mm: 8
      method: velocity
  - placement:
      tool: data/bent_gun.txt
      tool_path: {source: from_spray_path, n_poses: 10000, roll_deg: [270]}
      execution: {controller_rate_hz: 250, gun_signal: doSpray, zone: z1}
      reduction: obstacle_aware
      grid: [16, 16, 12]
      healpix_nside: 1
      methods: [lhs, cma_es]
      budgets: {lhs_samples: 150, cma_max_evaluations: 150, cma_design_samples: 0, cma_starts: 2, cma_first_round: 50}
      max_tilt_deg: 30
output: {images: [coating_error, path]}
