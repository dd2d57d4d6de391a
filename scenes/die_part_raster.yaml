# The deep-drawing die part of thesis Sec. 2.8 (340 x 140 x 60 mm, ~24,600 triangles) coated by a plain
# top-down raster: the flat top and flange get close to the target, the drafted walls get far less
# (grazing impact) -- the error map shows why the thesis optimises gun distance and direction.
name: die-part-raster
workpiece: {shape: die_part, edge_mm: 2.7}
target: {kind: constant, thickness_mm: 0.2}
gun: {opening_angle_deg: 18.33, flow_mm3_s: 300, profile: gaussian, sticking: constant}
tasks:
  - simulate:
      raster: {standoff_mm: 100, pitch_mm: 15, speed_mm_s: 100, direction: x, sample_mm: 2}
output: {images: [coating_error, coating_height, guns]}
