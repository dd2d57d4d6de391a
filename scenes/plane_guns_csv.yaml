# Three stationary gun configurations read from a CSV table (positions in the workpiece frame, mm;
# directions from the gun towards the surface; spray times in s) over a flat plate.
name: plane-three-guns
workpiece: {shape: plane, size_mm: [200, 200], edge_mm: 2}
target: {kind: constant, thickness_mm: 0.1}
gun: {opening_angle_deg: 18.33, flow_mm3_s: 300, profile: uniform, sticking: constant}
tasks:
  - simulate: {guns_csv: data/three_guns.csv}
output: {images: [coating_error, coating_height, guns]}
