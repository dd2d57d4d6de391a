# Thesis Sec. 3.6.3, Fig. 3.16-3.18: coating-error-controlled path interval adaptation on the deep-drawing
# die part (340 x 140 x 60 mm) with 16 mm fillets (as in cover_die_part_fillet16.yaml; 6,162 triangles at
# edge 5 mm, the thesis's mesh has 6,170), constant target 0.2 mm. Iteration 0: isolines 10 mm apart from
# the straight part of the flange's lower edge, gun along the normals at 100 mm, one speed. Five updates
# by Eq. 3.11 without smoothing, then five with the update smoothed by geodesic Gaussian convolution
# (radius 10 mm). Metrics at least a footprint radius (33.1 mm) inside the boundary.
# Thesis (its own CAD part): iteration 1 rmse 3.87 % / max 9.2 %; iteration 5 with smoothing 1.94 % / 5.7 %.
# Measured 2026-12-17 (rmse / max %): constant path 4.21 / 10.95; without smoothing iteration 1 2.09 / 7.42,
# 3 1.24 / 4.42, 5 1.05 / 3.19; with smoothing 2.30 / 7.59, 1.32 / 4.56, 1.14 / 3.64.
# With the default 5 mm fillets (workpiece {shape: die_part, edge_mm: 5.5}, seed x from -116 to 116) the
# fillets turn 80 degrees within one path interval and the method converges more slowly: constant 12.25 /
# 36.85, without smoothing iteration 1 6.41 / 22.37, 5 3.85 / 13.81; with smoothing iteration 5 4.85 / 19.74.
# rim_blend (paths/rim_blend.py), measured 2026-12-18: whole part, iteration 5, without smoothing rmse
# 4.19 -> 1.37 %, max 29.9 -> 5.03 %; with smoothing 5.36 -> 1.41 %, 42.0 -> 5.32 % (inside: the same
# without smoothing, 1.139 / 3.619 -> 1.138 / 3.599 % with it). With the blend's speeds bounded to the on-part
# speed range times rim_blend_speed_factor 2 (75-300 mm/s beside the part, 2026-12-18 10:30): whole part 1.365 /
# 5.098 % without smoothing, 1.389 / 5.379 % with it; inside unchanged.
name: spray-path-die-part-error-controlled
workpiece: {shape: die_part, edge_mm: 5.0, fillet_mm: 16, corner_radius_mm: 17}
target: {kind: constant, thickness_mm: 0.2}
gun: {opening_angle_deg: 18.33, flow_mm3_s: 300, profile: gaussian, sticking: constant}
tasks:
  - spray_path:
      pattern: direction_parallel
      seed_curve: {polyline: [[-98, -70, 0], [98, -70, 0]]}
      spacing_mm: 10
      method: error_controlled
      standoff_mm: 100
      error_control: {iterations: 5}
      rim_blend: true
  - spray_path:
      pattern: direction_parallel
      seed_curve: {polyline: [[-98, -70, 0], [98, -70, 0]]}
      spacing_mm: 10
      method: error_controlled
      standoff_mm: 100
      error_control: {iterations: 5, smoothing_radius_mm: 10}
      rim_blend: true
output: {images: [coating_error, path, convergence]}
