# Thesis Sec. 3.6.1 / Fig. 3.14: a cover of the saddle (Table 2.1 set-up) turned into a spray path by
# velocity adaptation (gun poses and spray time densities interpolated onto the isolines, speeds by
# Eq. 3.8), next to the baseline: the same isolines at constant speed along the normals at 100 mm.
name: spray-path-saddle-velocity
workpiece: {shape: saddle, size_mm: [200, 200], edge_mm: 4}
target: {kind: gaussian, base_mm: 0.1, peak_mm: 0.05, sigma_mm: 40}
gun: {opening_angle_deg: 18.33, flow_mm3_s: 300, profile: gaussian, sticking: constant}
tasks:
  - cover:
      distance_mm: {desired: 100, min: 50, max: 130}
      weights: {error: 1, distance: 20, time: 20, regular: 0.008}
      spacing_mm: 4
  # speeds corrected by the simulated coating (speed_corrections, default 2 rounds): inside rmse / max
  # 0.065 / 0.158 % as planned -> 0.022 / 0.083 % (session 9)
  - spray_path: {pattern: direction_parallel, seed_curve: boundary_lower, spacing_mm: 8, method: velocity}
  - spray_path: {pattern: direction_parallel, seed_curve: boundary_lower, spacing_mm: 8, method: constant, standoff_mm: 100}
output: {images: [coating_error, path]}
