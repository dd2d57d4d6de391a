# Thesis Fig. 3.10: cusp heights of a ball-end finishing path on the 200 mm saddle (z = (x^2 - y^2) /
# (2 * 400 mm)), tool radius 25 mm, a spiral from the centre, isotropic vs cusp-adapted. The thesis
# gives no cusp bound; h_0 = 0.1 mm here. The isotropic spacing is the Eq. 3.3 interval at the most
# convex point (4.34 mm for k1 = 1/400 mm); the adapted interval runs from 4.34 mm (convex direction)
# to 4.62 mm (concave direction). The spiral starts at the centre and reaches the first loop after one
# turn, so the first loop's offset sets the cusps round the centre: with first_offset 0.75 the cusp
# maxima between segments there are 0.79-1.02 h_0 (measured; 0.5 gives 0.71 h_0, 1 gives 1.15 h_0).
name: milling-saddle
workpiece: {shape: saddle, size_mm: [200, 200], edge_mm: 1.25, jitter: 0.3}
target: {kind: constant, thickness_mm: 0.02}  # not used by milling tasks (the schema asks for a target)
tasks:
  - milling: {tool_radius_mm: 25, cusp_height_mm: 0.1, pattern: contour_parallel, spiral: true,
              seed_curve: {point: [0, 0, 0]}, first_offset: 0.75, metric: isotropic}
  - milling: {tool_radius_mm: 25, cusp_height_mm: 0.1, pattern: contour_parallel, spiral: true,
              seed_curve: {point: [0, 0, 0]}, first_offset: 0.75, metric: cusp_adapted}
output: {images: [cusp_height]}
