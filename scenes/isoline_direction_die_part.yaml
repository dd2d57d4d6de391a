name: isoline-direction-die-part
description: >
  Thesis Sec. 4.5.4 (Fig. 4.10-4.11): the seed curve of direction-parallel paths on the deep-drawing
  die part (about 24,000 triangles) by grid search, 33 sample points x (20 + 20 refinement) directions,
  the Pareto set of (f_#, f_kn, f_kg) and a weighted-sum choice; then a spray path along the isolines
  of the chosen seed.
workpiece: {shape: die_part, edge_mm: 2.73}
target: {kind: constant, thickness_mm: 0.02}
tasks:
  - isoline_optimisation:
      mode: direction
      spacing_mm: 10
      sample_points: 33
      directions: 20
      refinement_directions: 20
      curvature_group: 3
      weights: {count: 1.0, normal_curvature: 0.2, geodesic_curvature: 0.2}
  - spray_path:
      seed_curve: from_optimisation
      spacing_mm: 10
      standoff_mm: 100
output:
  images: [front, isolines, path, coating_error]
