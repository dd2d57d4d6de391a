# Thesis Sec. 3.6.3, Fig. 3.16-3.18: coating-error-controlled path interval adaptation on the deep-drawing
# die part (340 x 140 x 60 mm; 6,236 triangles at edge 5.5 mm, the thesis's mesh has 6,170), constant
# target 0.2 mm. Iteration 0: isolines 10 mm apart from the lower edge of the flange, gun along the
# normals at 100 mm, one speed. Five updates by Eq. 3.11 without smoothing, then five with the update
# smoothed by geodesic Gaussian convolution (radius 10 mm).
# Thesis (its own CAD part): iteration 1 rmse 3.87 % / max 9.2 %; iteration 5 with smoothing 1.94 % / 5.7 %.
name: spray-path-die-part-error-controlled
workpiece: {shape: die_part, edge_mm: 5.5}
target: {kind: constant, thickness_mm: 0.2}
gun: {opening_angle_deg: 18.33, flow_mm3_s: 300, profile: gaussian, sticking: constant}
tasks:
  - spray_path:
      pattern: direction_parallel
      seed_curve: {polyline: [[-116, -70, 0], [116, -70, 0]]}
      spacing_mm: 10
      method: error_controlled
      standoff_mm: 100
      error_control: {iterations: 5}
  - spray_path:
      pattern: direction_parallel
      seed_curve: {polyline: [[-116, -70, 0], [116, -70, 0]]}
      spacing_mm: 10
      method: error_controlled
      standoff_mm: 100
      error_control: {iterations: 5, smoothing_radius_mm: 10}
output: {images: [coating_error, path, convergence]}
