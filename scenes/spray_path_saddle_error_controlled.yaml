# Thesis Sec. 3.6.2-3.6.3, Fig. 3.14-3.15(a, b): coating-error-controlled path interval adaptation on the
# saddle with the Gaussian target. Iteration 0 is the constant path (isolines 8 mm apart from the lower
# side, gun along the normals at 100 mm, one speed); each iteration multiplies the interval by h / h_target
# (Eq. 3.11), taken at least a footprint radius inside the boundary and filled into the band from there.
# Thesis: iteration 1 rmse 0.93 % / max 1.73 %, iteration 2 rmse 0.11 % / max 0.66 % (inside the band).
# The mesh is the thesis's size (22,686 triangles at edge 2.05 mm; thesis 22,440). No visibility test: the
# saddle cannot shadow itself from guns along its normals (with it: the same coating, 0 pairs blocked).
# rim_blend: the overruns and edge passes beside the part spray by the coverage the part already gets
# (paths/rim_blend.py); it changes nothing inside the band. Measured 2026-12-18: whole part, iteration 2,
# rmse 3.71 -> 1.27 %, max 36.0 -> 3.23 % (the V-shaped last isolines' passes met at the far edge's middle).
name: spray-path-saddle-error-controlled
workpiece: {shape: saddle, size_mm: [200, 200], edge_mm: 2.05}
target: {kind: gaussian, base_mm: 0.1, peak_mm: 0.05, sigma_mm: 40}
gun: {opening_angle_deg: 18.33, flow_mm3_s: 300, profile: gaussian, sticking: constant}
tasks:
  - spray_path:
      pattern: direction_parallel
      seed_curve: boundary_lower
      spacing_mm: 8
      method: error_controlled
      standoff_mm: 100
      visibility: false
      error_control: {iterations: 2}
      rim_blend: true
output: {images: [coating_error, path, convergence]}
