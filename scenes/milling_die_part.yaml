# Thesis Fig. 3.11: cusp heights of a ball-end finishing path on the die part, tool radius 12 mm, the
# seed at the lower boundary (the straight part of the flange edge at y = -70 mm), isotropic vs
# cusp-adapted. The default die part's 5 mm concave fillets are more concave than a 12 mm ball (the
# task refuses them, naming the region), so the part has 16 mm fillets (as cover_die_part_fillet16.yaml):
# its strongly curved region is the convex 16 mm fillet round the plateau. The thesis gives no cusp
# bound; h_0 = 0.1 mm here. The isotropic spacing is the Eq. 3.3 interval at the most convex point
# (2.3 mm on the convex fillet); the adapted interval is 3.1 mm on the flat plateau, flange and walls
# across, and 6.2 mm across the concave fillet. The distance from the lower side has a seam at each end
# of the part (on the far wall and flange, where the front round the end meets the front over the
# plateau); seam_passes (default true) adds a pass along each, where the isolines' corners leave holes.
name: milling-die-part
workpiece: {shape: die_part, edge_mm: 1.0, jitter: 0.3, fillet_mm: 16, corner_radius_mm: 17}
target: {kind: constant, thickness_mm: 0.02}  # not used by milling tasks (the schema asks for a target)
tasks:
  - milling: {tool_radius_mm: 12, cusp_height_mm: 0.1, pattern: direction_parallel,
              seed_curve: {polyline: [[-99, -70, 0], [99, -70, 0]]}, metric: isotropic}
  - milling: {tool_radius_mm: 12, cusp_height_mm: 0.1, pattern: direction_parallel,
              seed_curve: {polyline: [[-99, -70, 0], [99, -70, 0]]}, metric: cusp_adapted}
output: {images: [cusp_height]}
