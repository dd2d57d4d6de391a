# Default demo: a zigzag raster over a 200 x 200 mm plate, simulated and compared with a constant target.
# Expected coat for an endless raster: V_T / (speed * pitch) = 300 / (1000 * 15) = 0.02 mm; the pitch
# is about 1.8 sigma of the Gaussian footprint at 100 mm (sigma = gamma / 4): the stripes show in the error.
name: demo-plane-raster
description: straight-line raster at 100 mm stand-off over a flat plate
random_seed: 0
workpiece: {shape: plane, size_mm: [200, 200], edge_mm: 2}
target: {kind: constant, thickness_mm: 0.02}
gun: {opening_angle_deg: 18.33, flow_mm3_s: 300, profile: gaussian, sticking: constant}
tasks:
  - simulate:
      raster: {standoff_mm: 100, pitch_mm: 15, speed_mm_s: 1000, direction: x, sample_mm: 2}
output: {images: [coating_error, coating_height, guns]}
