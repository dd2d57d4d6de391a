# Thesis Sec. 3.6.1 (end), Eq. 3.10, Fig. 3.15(c): the cover of the saddle (Table 2.1 set-up) turned into
# a spray path by path interval adaptation: one gun speed for the whole path, the path interval
# omega_v = 1 / (v t_M,v) from the cover's spray time density at each vertex, isolines at increment 1
# of the distance under D_v = I / omega_v^2, and the gun run at that speed with the cover's poses.
# The second path takes its speeds from a first isotropic path instead (end of Sec. 3.6.1): the Eq. 3.8
# speeds along it, clipped to the range a robot could run (here 300-380 mm/s), carried to the vertices.
# Thesis: rmse 0.25 %, max 1.3 % at least a footprint radius inside the boundary. Measured 2026-12-17 on
# this mesh (22,686 triangles, the thesis's size; the cover takes ~3.5 min of the ~4 min run): constant
# speed 0.088 % / 0.493 %, speed from the limits 0.106 % / 0.456 %. At edge_mm 4 (5,974 triangles):
# 0.170 % / 1.416 %.
name: spray-path-saddle-interval
workpiece: {shape: saddle, size_mm: [200, 200], edge_mm: 2.05}
target: {kind: gaussian, base_mm: 0.1, peak_mm: 0.05, sigma_mm: 40}
gun: {opening_angle_deg: 18.33, flow_mm3_s: 300, profile: gaussian, sticking: constant}
tasks:
  - cover:
      distance_mm: {desired: 100, min: 50, max: 130}
      weights: {error: 1, distance: 20, time: 20, regular: 0.008}
      spacing_mm: 4
  - spray_path: {pattern: direction_parallel, seed_curve: boundary_lower, spacing_mm: 8, method: interval}
  - spray_path: {pattern: direction_parallel, seed_curve: boundary_lower, spacing_mm: 8, method: interval,
                 speed_limits_mm_s: [300, 380]}
output: {images: [coating_error, path]}
