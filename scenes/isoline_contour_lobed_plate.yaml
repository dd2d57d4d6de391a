name: isoline-contour-lobed-plate
description: >
  Thesis Sec. 4.4.6 (Fig. 4.7-4.8): contour-parallel isoline optimisation by weighted medial axes on a
  plate of the thesis's mesh size (129 x 129 vertices, 32,768 faces; one convex top with three lobes
  and concave necks, two sharp 60-degree corners). Its boundary distance has three peaks; CMA-ES on
  Eq. 4.9 (c = 100 / 30 / 300 / 1, 2,000 evaluations) leaves one. Then a contour-parallel spray path
  along the isolines of the optimised depth.
workpiece: {shape: lobed_plate}
target: {kind: constant, thickness_mm: 0.02}
tasks:
  - isoline_optimisation:
      mode: contour
      spacing_mm: 3
      pruning: {rule: slope, threshold: 0.5}
      objective_weights: {kg: 100, top: 30, grad: 300, iso: 1}
      budget: 2000
  - spray_path:
      pattern: contour_parallel
      seed_curve: from_optimisation
      spacing_mm: 10
      standoff_mm: 100
      edge_passes: 0
      visibility: false
output:
  images: [isolines, path, coating_error]
