# Thesis Table 2.1 (plane row): gun configuration cover of a 200 x 200 mm patch, Gaussian-plus-constant
# target, gamma 18.33 deg, V_T 300 mm^3/s, weights C_e 1, C_d 20, C_t 20, C_sd 0.008 (Sec. 2.8).
name: cover-plane
workpiece: {shape: plane, size_mm: [200, 200], edge_mm: 4}
target: {kind: gaussian, base_mm: 0.1, peak_mm: 0.05, sigma_mm: 40}
gun: {opening_angle_deg: 18.33, flow_mm3_s: 300, profile: gaussian, sticking: constant}
tasks:
  - cover:
      distance_mm: {desired: 100, min: 50, max: 130}
      weights: {error: 1, distance: 20, time: 20, regular: 0.008}
      spacing_mm: 4
      boundary: {mode: extend}
output: {images: [coating_error, cover_distance, cover_time_density, convergence]}
