# Thesis Sec. 2.8, Fig. 2.7: gun configuration cover of the deep-drawing die part (340 x 140 x 60 mm,
# 24,584 triangles at edge 2.7 mm), constant target 0.2 mm, distances in [50, 130] mm. Guns every 6 mm
# on the part plus its virtual boundary extension (~3,090 guns, ~930 of them beyond the boundary; the
# thesis used 3,097), height samples re-sampled every 3.24 mm (~7,520; thesis 7,537), separate from the
# guns. inner_iterations 50: the LM steps are solved inexactly (lsmr); 200 gives the same result in
# twice the time. Measured 2026-12-14 (2-core machine, default Gaussian profile sigma = gamma / 4):
# rmse 1.73 %, max 9.20 % from 8.86 % / 30.6 % in 8 iterations; plan_cover 14.3 s end to end
# (placement 2.6, cone pairs 0.2, visibility 0.9, gun graph 0.6, optimisation 8.6, vertex check 1.3).
# The thesis reports 0.53 % / 2.72 % (from 7.83 % / 18 %) on its own CAD part: not reached here; the
# remaining error sits on the 5 mm fillets, far smaller than the >= 17 mm footprint.
name: cover-die-part
workpiece: {shape: die_part, edge_mm: 2.7}
target: {kind: constant, thickness_mm: 0.2}
gun: {opening_angle_deg: 18.33, flow_mm3_s: 300, profile: gaussian, sticking: constant}
tasks:
  - cover:
      distance_mm: {desired: 100, min: 50, max: 130}
      weights: {error: 1, distance: 20, time: 20, regular: 0.008}
      spacing_mm: 6.0
      samples: resampled
      sample_spacing_mm: 3.24
      boundary: {mode: extend}
      inner_iterations: 50
      ftol: 1.0e-4
output: {images: [coating_error, cover_distance, cover_time_density, convergence]}
