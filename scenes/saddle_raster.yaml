# A saddle patch (thesis Sec. 2.8 basic shape) under a y-direction raster, Gaussian-plus-constant target.
name: saddle-raster
workpiece: {shape: saddle, size_mm: [200, 200], edge_mm: 3}
target: {kind: gaussian, base_mm: 0.02, peak_mm: 0.01, sigma_mm: 40}
gun: {opening_angle_deg: 18.33, flow_mm3_s: 300, profile: beta, beta: 2.5, sticking: cos_power, sticking_exponent: 1}
tasks:
  - simulate:
      raster: {standoff_mm: 120, pitch_mm: 25, speed_mm_s: 500, direction: y, sample_mm: 2}
output: {images: [coating_error, coating_height]}
