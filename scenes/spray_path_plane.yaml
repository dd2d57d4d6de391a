# Direction-parallel spray path on a flat plate: isolines of the geodesic distance to the lower side,
# 10 mm apart, joined as a zigzag, with edge passes and overruns past the rim. Constant speed chosen so
# that an endless path lays the target: v = V_T / (h omega) = 300 / (0.02 * 10) = 1500 mm/s.
name: spray-path-plane
workpiece: {shape: plane, size_mm: [200, 200], edge_mm: 2}
target: {kind: constant, thickness_mm: 0.02}
gun: {opening_angle_deg: 18.33, flow_mm3_s: 300, profile: gaussian, sticking: constant}
tasks:
  - spray_path: {pattern: direction_parallel, seed_curve: boundary_lower, spacing_mm: 10, method: constant, standoff_mm: 100}
output: {images: [coating_error, path]}
