# Thesis Sec. 3.6.2 in a real booth: the constant path (isolines 8 mm apart from the lower side, gun along
# the normal at 100 mm) was sprayed and the coat measured on a 10 mm grid (data/plane_measured_thickness.csv:
# x_mm, y_mm, z_mm, thickness_mm; here 5 % thinner towards +x and a 12 % thin streak along x = 30 mm). The
# measurement replaces the simulation in the first Eq. 3.11 update; the corrected path is
# 01_spray_path/iteration_1/path.csv. Its simulated coat (report) is what the model predicts for it; in the
# booth it should lay the target where the booth differs from the model as measured.
name: spray-path-plane-measured
workpiece: {shape: plane, size_mm: [200, 200], edge_mm: 3}
target: {kind: constant, thickness_mm: 0.05}
gun: {opening_angle_deg: 18.33, flow_mm3_s: 300, profile: gaussian, sticking: constant}
tasks:
  - spray_path:
      pattern: direction_parallel
      seed_curve: boundary_lower
      spacing_mm: 8
      method: error_controlled
      standoff_mm: 100
      error_control: {iterations: 1, measured: data/plane_measured_thickness.csv}
output: {images: [path]}
