name: isoline-contour-pareto-lobed-plate
description: >
  Thesis Sec. 4.4.6 (Fig. 4.6-4.7): the Pareto set of (f_kg, f_top, f_grad, f_iso) of the contour-parallel
  isoline optimisation on the thesis-size lobed plate (16,641 vertices, 32,768 faces) by MO-CMA-ES with
  the thesis's population 250 and 50,000 evaluations, started around the distance weighting (sigma 1).
  The balanced member is chosen; the pictures are the front's pairwise projections, the isolines of the
  four extremal members and of the balanced one beside the original.
workpiece: {shape: lobed_plate}
target: {kind: constant, thickness_mm: 0.02}
tasks:
  - isoline_optimisation:
      mode: contour
      spacing_mm: 3
      pruning: {rule: slope, threshold: 0.5}
      pareto: true
      population: 250
      budget: 50000
output:
  images: [front, isolines]
