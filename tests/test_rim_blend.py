"""Spray weights of the overruns and edge passes beside the part (spraytaichi.paths.rim_blend)."""

import numpy as np
import pytest
import scipy.sparse as sp

from spraytaichi.compute.bvh import TriangleBVH
from spraytaichi.deposition.coating import coating_heights, influence_pairs, pair_fluxes, sample_points_at_vertices
from spraytaichi.deposition.gun import GunModel
from spraytaichi.paths import rim_blend
from spraytaichi.paths.patterns import SurfacePath, direction_parallel
from spraytaichi.paths.spray_path import add_overruns, constant_speed_path, gun_samples, path_guns, speed_for_height
from spraytaichi.surface.mesh import Surface
from spraytaichi.surface.shapes import make_shape


@pytest.fixture(scope="module")
def plate(taichi_cpu):
    shape = make_shape("plane", edge_mm=4.0, size_mm=(90.0, 90.0))
    return Surface(shape.vertices, shape.faces, given_normals=shape.normals, boundary_sides=shape.boundary_sides,
                   name="plane")


@pytest.fixture(scope="module")
def plate_path(plate):
    """Isolines 10 mm apart from the lower side with 4 edge passes and overruns of a footprint radius."""
    return add_overruns(direction_parallel(plate, "boundary_lower", 10.0, edge_passes=4),
                        GunModel().footprint_radius(100.0), plate)


def simulate(plate, gun, spray, bvh):
    guns = path_guns(spray)
    samples = sample_points_at_vertices(plate)
    pairs = influence_pairs(bvh, gun, guns, samples)
    return guns, samples, pairs, coating_heights(gun, guns, samples, pairs)


def blend_problem(plate, plate_path, gun, bvh, speed: float):
    """The plate path cut into pieces and run at one speed: (path, piece, spray, pairs, coating, each pair's
    piece, each pair's height, which pairs are beside the part, the coating of the guns on the part)."""
    path, piece = rim_blend.separate_pieces(plate_path, rim_blend.off_part_pieces(plate_path, 10.0))
    spray = constant_speed_path(path, standoff_mm=100.0, speed_mm_s=speed)
    guns, samples, pairs, coating = simulate(plate, gun, spray, bvh)
    pair_piece = rim_blend.gun_pieces(piece, gun_samples(spray)[0])[pairs.gun]
    heights = gun.flow * pair_fluxes(gun, guns, samples, pairs) * guns.times[pairs.gun]
    beside = pair_piece >= 0
    fixed = np.bincount(pairs.sample[~beside], weights=heights[~beside], minlength=plate.n_vertices)
    return path, piece, spray, pairs, coating, pair_piece, heights, beside, fixed


def test_separated_path_has_every_move_in_one_piece_and_sprays_the_same(plate, plate_path):
    gun, bvh = GunModel(), TriangleBVH(plate.vertices, plate.faces)
    path = plate_path
    piece = rim_blend.off_part_pieces(path, 10.0)
    assert (piece[path.on_surface] == -1).all() and (piece[~path.on_surface] >= 0).all()
    separated, new_piece = rim_blend.separate_pieces(path, piece)
    step = np.linalg.norm(np.diff(separated.points, axis=0), axis=1)
    moves = np.flatnonzero(separated.impact_move & (step > 0))
    assert (new_piece[moves] == new_piece[moves + 1]).all()
    assert len(separated) > len(path)  # the joins got their copies
    speed = speed_for_height(gun, 0.02, 10.0)
    before = simulate(plate, gun, constant_speed_path(path, standoff_mm=100.0, speed_mm_s=speed), bvh)
    after = simulate(plate, gun, constant_speed_path(separated, standoff_mm=100.0, speed_mm_s=speed), bvh)
    assert after[0].total_time == pytest.approx(before[0].total_time, rel=1e-12)
    np.testing.assert_allclose(after[3], before[3], rtol=1e-9, atol=1e-15)


def test_blend_predicts_the_coating_of_the_blended_path_and_lowers_the_error(plate, plate_path):
    gun, bvh = GunModel(), TriangleBVH(plate.vertices, plate.faces)
    target = np.full(plate.n_vertices, 0.02)
    speed = speed_for_height(gun, 0.02, 10.0)
    path, piece, spray, pairs, unblended, pair_piece, heights, beside, fixed = blend_problem(plate, plate_path, gun,
                                                                                          bvh, speed)
    blend = rim_blend.blend_weights(piece, pairs.sample[beside], pair_piece[beside], heights[beside], fixed, target,
                                    plate.vertex_areas)
    assert blend.n_pieces == piece.max() + 1 and 0 < blend.n_off < blend.n_pieces
    assert ((blend.weight == 0) | (blend.weight >= rim_blend.WEIGHT_DROP)).all()
    assert (blend.weight <= rim_blend.WEIGHT_MAX).all()
    blended = rim_blend.apply_blend(path, blend)
    result = simulate(plate, gun, constant_speed_path(blended, standoff_mm=100.0, speed_mm_s=speed), bvh)[3]
    np.testing.assert_allclose(result, blend.predicted, rtol=1e-9, atol=1e-12)  # the linear model is exact

    def squared_error(h):
        return float(np.dot(plate.vertex_areas, (h - target) ** 2))

    assert squared_error(result) < squared_error(unblended)


def test_two_identical_passes_share_the_coating_they_both_lay():
    # fixed + a w1 + a w2 with target fixed + a: min |a (w1 + w2 - 1)|^2 + l ((w1 - 1)^2 + (w2 - 1)^2),
    # l = REGULARISATION |a|^2, gives w1 = w2 = (1 + REGULARISATION) / (2 + REGULARISATION)
    rng = np.random.default_rng(3)
    column = rng.uniform(0.0, 1.0, 50)
    matrix = sp.csr_matrix(np.column_stack([column, column]))
    fixed = rng.uniform(0.0, 1.0, 50)
    weight = rim_blend.solve_weights(matrix, fixed, fixed + column, np.ones(50))
    share = (1 + rim_blend.REGULARISATION) / (2 + rim_blend.REGULARISATION)
    np.testing.assert_allclose(weight, [share, share], rtol=1e-6)


def test_apply_blend_removes_pieces_switched_off_and_splits_their_segment():
    points = np.column_stack([np.arange(6.0), np.zeros(6), np.zeros(6)])
    path = SurfacePath(points=points, face=np.zeros(6, dtype=np.int64), bary=np.full((6, 3), 1 / 3),
                       normals=np.tile([0.0, 0.0, 1.0], (6, 1)), segment=np.zeros(6, dtype=np.int64),
                       interval=np.full(6, 10.0), iso_value=np.zeros(6),
                       on_surface=np.array([False, False, False, True, False, False]))
    piece = np.array([0, 1, 1, -1, 2, 2])
    blend = rim_blend.BlendResult(piece=piece, weight=np.array([0.5, 0.0, 2.0]), predicted=np.zeros(1))
    result = rim_blend.apply_blend(path, blend)
    np.testing.assert_array_equal(result.points[:, 0], [0, 3, 4, 5])
    np.testing.assert_array_equal(result.spray_weight, [0.5, 1.0, 2.0, 2.0])
    np.testing.assert_array_equal(result.impact_move, [False, True, True])  # the gun is off over the gap


@pytest.mark.slow
def test_rim_blend_scene_key_lowers_the_whole_part_error_and_reports_its_pieces(tmp_path, taichi_cpu):
    import json

    from scene_helpers import base_scene, run_cli, write_scene

    task = {"pattern": "direction_parallel", "seed_curve": "boundary_lower", "spacing_mm": 10, "method": "constant",
            "standoff_mm": 100}
    reports = []
    for blend in (False, True):
        scene = base_scene(tasks=[{"spray_path": {**task, "rim_blend": blend}}], output={"images": [], "csv": False})
        out = tmp_path / f"blend_{blend}"
        assert run_cli(["run", write_scene(tmp_path, scene, f"scene_{blend}.yaml"), "--out", out, "--quiet"]) == 0
        reports.append(json.loads((out / "report.json").read_text())["tasks"][0])
    plain, blended = reports
    assert "rim_blend_pieces" not in plain["path"]
    assert blended["path"]["rim_blend_pieces"] > blended["path"]["rim_blend_off"] >= 0
    assert blended["metrics"]["rmse_percent"] < plain["metrics"]["rmse_percent"]
    # the blend acts beside the part only: a footprint radius inside, the coat is the same
    assert blended["metrics"]["interior"]["rmse_percent"] == pytest.approx(plain["metrics"]["interior"]["rmse_percent"],
                                                                           rel=1e-9)


def test_a_pass_copy_on_the_rim_counts_as_beside_the_part(plate):
    # the 90 mm plate's rim is at x = 45; spacing 10 mm: within 0.5 mm of the rim (either side) is the
    # pass along the rim, farther inside is over the part, past the rim is beside it
    from spraytaichi.paths.patterns import OFF_PART_FRACTION, distance_to_rim, off_part

    points = np.array([[45.0, 0.0, 0.0], [44.8, 0.0, 0.0], [45.3, 0.0, 0.0], [40.0, 0.0, 0.0], [50.0, 0.0, 0.0],
                       [0.0, 0.0, 3.0]])
    np.testing.assert_allclose(distance_to_rim(plate, points[:2]), [0.0, 0.2], atol=1e-9)
    assert OFF_PART_FRACTION * 10.0 == pytest.approx(0.5)
    np.testing.assert_array_equal(off_part(plate, points, 10.0), [True, True, True, False, True, False])


def test_speed_weight_bounds_keep_each_piece_in_the_range():
    # range [80, 150] mm/s; w runs the gun at speed / w. Piece 0 at 100..120 mm/s: w in [120 / 150,
    # 100 / 80] = [0.8, 1.25]; piece 1 at 300: [2, min(WEIGHT_MAX, 3.75)] = [2, 2]; piece 2 at 400 must go
    # at w >= 400 / 150 = 2.67 > WEIGHT_MAX, so the cap yields: [2.67, 2.67]; piece 3 at 100 and 400 cannot
    # keep both in range (w >= 2.67 and w <= 1.25): only off. Per-point highs (a robot's limit) bound each
    # point: piece 0 with 100 mm/s allowed at its 120 mm/s point needs w >= 1.2.
    piece = np.array([-1, 0, 0, 0, -1, 1, 1, 2, 3, 3])
    speed = np.array([90.0, 100.0, 120.0, 110.0, 90.0, 300.0, 300.0, 400.0, 100.0, 400.0])
    lower, upper = rim_blend.speed_weight_bounds(piece, speed, 80.0, 150.0)
    np.testing.assert_allclose(lower, [0.8, 2.0, 400 / 150, 400 / 150])
    np.testing.assert_allclose(upper, [1.25, rim_blend.WEIGHT_MAX, 400 / 150, 1.25])
    assert (lower <= upper).tolist() == [True, True, True, False]
    high = np.full(len(speed), 150.0)
    high[2] = 100.0
    lower, upper = rim_blend.speed_weight_bounds(piece, speed, 80.0, high)
    assert lower[0] == pytest.approx(1.2) and upper[0] == pytest.approx(1.25)
    with pytest.raises(rim_blend.PathError, match=r"speed range .* 0 < low <= high"):
        rim_blend.speed_weight_bounds(piece, speed, 150.0, 80.0)


def test_bounded_blend_keeps_the_speeds_beside_the_part_in_range_and_is_the_box_optimum(plate, plate_path):
    # parallel isolines on a plane at one speed v, a target rising by 50 % from x = -45 to 45 mm: the
    # overruns at the ends of the lines ask for weights from below 0.8 to above 1.25. Beside the part the
    # gun may run at [0.8 v, 1.25 v] only, so each piece is off or has w in [0.8, 1.25]: the limits bind
    from scipy.optimize import lsq_linear

    gun, bvh = GunModel(), TriangleBVH(plate.vertices, plate.faces)
    target = 0.02 * (1.0 + plate.vertices[:, 0] / 180.0)
    speed = speed_for_height(gun, 0.02, 10.0)
    low, high = 0.8 * speed, 1.25 * speed
    path, piece, spray, pairs, _, pair_piece, heights, beside, fixed = blend_problem(plate, plate_path, gun, bvh,
                                                                                  speed)
    lower, upper = rim_blend.speed_weight_bounds(piece, spray.speed, low, high)
    np.testing.assert_allclose(lower, 0.8)
    np.testing.assert_allclose(upper, 1.25)
    args = (piece, pairs.sample[beside], pair_piece[beside], heights[beside], fixed, target, plate.vertex_areas)
    free = rim_blend.blend_weights(*args)
    assert free.weight[free.weight > 0].min() < 0.8 and free.weight.max() > 1.25  # the limits bind
    blend = rim_blend.blend_weights(*args, lower, upper)
    on = blend.weight > 0
    assert 0 < blend.n_off < blend.n_pieces
    assert ((blend.weight[on] >= 0.8 - 1e-12) & (blend.weight[on] <= 1.25 + 1e-12)).all()
    assert np.isclose(blend.weight[on], 0.8).any() and np.isclose(blend.weight[on], 1.25).any()
    blended = rim_blend.apply_blend(path, blend)
    run = constant_speed_path(blended, standoff_mm=100.0, speed_mm_s=speed)
    sprays = np.r_[blended.impact_move, False] | np.r_[False, blended.impact_move]
    gun_speed = run.speed[sprays & ~blended.on_surface]
    assert gun_speed.min() >= low * (1 - 1e-12) and gun_speed.max() <= high * (1 + 1e-12)
    np.testing.assert_allclose(run.speed[blended.on_surface], speed)  # on the part the speed is the path's own
    # the pieces left on hold the optimum of the damped least squares within their box (scipy's lsq_linear
    # on [sqrt(areas) A; sqrt(lambda) I] w = [sqrt(areas) (target - fixed); sqrt(lambda) 1])
    matrix = sp.csr_matrix((heights[beside], (pairs.sample[beside], pair_piece[beside])),
                           shape=(plate.n_vertices, blend.n_pieces)).toarray()
    scale = np.sqrt(plate.vertex_areas)[:, None]
    column_norm = ((scale * matrix) ** 2).sum(axis=0)
    damping = rim_blend.REGULARISATION * column_norm[column_norm > 0].mean()
    system = np.vstack([scale * matrix[:, on], np.sqrt(damping) * np.eye(int(on.sum()))])
    rhs = np.r_[scale[:, 0] * (target - fixed), np.sqrt(damping) * np.ones(int(on.sum()))]
    reference = lsq_linear(system, rhs, bounds=(lower[on], upper[on]), tol=1e-12).x
    np.testing.assert_allclose(blend.weight[on], reference, atol=1e-5)


def test_interval_path_with_speed_limits_keeps_the_blended_speeds_in_them(tmp_path, taichi_cpu):
    # a cover of a plate, then method interval with limits [500, 650] mm/s around its Eq. 3.8 speeds
    # (~450-750 mm/s): with the blend every sprayed point, beside the part too, runs inside the limits
    import json

    from scene_helpers import base_scene, run_cli, write_scene

    path = {"pattern": "direction_parallel", "seed_curve": "boundary_lower", "spacing_mm": 10, "method": "interval",
            "speed_limits_mm_s": [500, 650], "rim_blend": True}
    scene = base_scene(
        name="blend-limits", workpiece={"shape": "plane", "size_mm": [150, 150], "edge_mm": 7.5},
        target={"kind": "constant", "thickness_mm": 0.05},
        tasks=[{"cover": {"distance_mm": {"desired": 100, "min": 50, "max": 130}, "spacing_mm": 14.0,
                          "weights": {"error": 1, "distance": 20, "time": 20, "regular": 0.008}}},
               {"spray_path": path}],
        output={"images": [], "csv": False})
    out = tmp_path / "result"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out, "--quiet"]) == 0
    facts = json.loads((out / "report.json").read_text())["tasks"][1]["path"]
    assert facts["rim_blend_pieces"] > facts["rim_blend_off"] > 0
    assert facts["rim_blend_speed_range_mm_s"] == [500.0, 650.0]
    assert facts["rim_blend_weight_min"] < 1.0 < facts["rim_blend_weight_max"]
    assert 500 - 1e-6 <= facts["speed_min_mm_s"] and facts["speed_max_mm_s"] <= 650 + 1e-6
    assert 500 - 1e-6 <= facts["rim_blend_speed_beside_min_mm_s"] <= facts["rim_blend_speed_beside_max_mm_s"] <= 650 + 1e-6


FIELD = {"workpiece_pose": {"xyz_m": [1.9, 0, 0.2]}, "speed_range_mm_s": [100, 2000]}


@pytest.mark.parametrize("keys, choice", [
    ({"method": "velocity", "rim_blend": "auto"}, (True, "auto: on")),
    ({"method": "error_controlled", "rim_blend": "auto"}, (True, "auto: on")),
    ({"method": "interval", "speed_limits_mm_s": [300, 380], "rim_blend": "auto"}, (True, "auto: on")),
    # constant and one-speed interval paths keep their one speed over the part (issue 12 part 4: off, they
    # broke the whole-part bar on every untuned part, 26-64 %; on, 0.5-7.4 %, the inside the same)
    ({"method": "constant", "rim_blend": "auto"}, (True, "auto: on")),
    ({"method": "interval", "rim_blend": "auto"}, (True, "auto: on")),
    ({"method": "interval", "speed_mm_s": 400, "rim_blend": "auto"}, (True, "auto: on")),
    ({"method": "interval", "speed_field": FIELD, "rim_blend": "auto"}, (False, "auto: off")),
    ({"method": "constant", "rim_blend": True}, (True, "on")),
    ({"method": "velocity", "rim_blend": False}, (False, "off")),
    ({"method": "interval", "speed_field": FIELD, "rim_blend": True},
     (True, "on")),
])
def test_rim_blend_auto_runs_for_every_method_without_a_robot_speed_field(keys, choice):
    from spraytaichi.scene import SprayPathTask
    from spraytaichi.tasks.spray_path import rim_blend_choice

    assert rim_blend_choice(SprayPathTask(**keys)) == choice


def test_rim_blend_key_takes_true_false_and_auto_from_yaml_and_nothing_else():
    import yaml
    from pydantic import ValidationError

    from spraytaichi.scene import SprayPathTask

    assert SprayPathTask().rim_blend == "auto"  # the default
    for text, value in (("true", True), ("false", False), ("auto", "auto")):
        assert SprayPathTask(**yaml.safe_load(f"rim_blend: {text}")).rim_blend == value
    with pytest.raises(ValidationError, match="rim_blend"):
        SprayPathTask(rim_blend="sometimes")


def test_rim_blend_auto_reports_whether_it_ran(tmp_path, taichi_cpu):
    # a plate: error_controlled (one iteration) under auto runs the blend in every iteration; constant under
    # auto runs it too and keeps its one speed over the part; rim_blend false leaves it off
    import json

    from scene_helpers import base_scene, run_cli, write_scene

    path = {"pattern": "direction_parallel", "seed_curve": "boundary_lower", "spacing_mm": 10, "standoff_mm": 100,
            "sample_mm": 2, "visibility": False, "rim_blend": "auto"}
    scene = base_scene(tasks=[{"spray_path": {**path, "method": "error_controlled", "error_control": {"iterations": 1}}},
                              {"spray_path": {**path, "method": "constant", "speed_mm_s": 1500}},
                              {"spray_path": {**path, "method": "constant", "speed_mm_s": 1500, "rim_blend": False}}],
                       output={"images": [], "csv": False})
    out = tmp_path / "result"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out]) == 0
    controlled, constant, off = (task["path"] for task in json.loads((out / "report.json").read_text())["tasks"])
    assert controlled["rim_blend"] == "auto: on"
    assert all(r["rim_blend"] == "auto: on" and r["rim_blend_pieces"] > 0 for r in controlled["iterations"])
    assert controlled["speed_min_mm_s"] < controlled["speed_max_mm_s"]  # the gun beside the part at its weights
    assert constant["rim_blend"] == "auto: on" and constant["rim_blend_pieces"] > 0
    assert constant["rim_blend_speed_on_part_mm_s"] == pytest.approx([1500.0, 1500.0], rel=1e-12)
    assert off["rim_blend"] == "off" and "rim_blend_pieces" not in off
    assert off["speed_min_mm_s"] == off["speed_max_mm_s"] == pytest.approx(1500.0, rel=1e-12)


def test_velocity_path_gun_stands_still_over_the_blend_joins(plate, plate_path):
    # separate_pieces puts an off-surface copy of an isoline's end where the line meets its overrun; the
    # velocity path took the cover's guns around off-surface points by position, so the gun jumped between
    # the end and its copy in a move of no length and no time (up to 3.3 mm on the cell's CAD panel), and
    # a tool path sampled inside that jump got equal time stamps. A synthetic cover whose axis tilts
    # nonlinearly in x: the two interpolations differ.
    from spraytaichi.paths.spray_path import cover_at_vertices, velocity_adapted_path

    x = plate.vertices[:, 0]
    axis = np.column_stack([0.4 * np.sin(x / 7.0), 0.2 * np.cos(x / 5.0), np.ones_like(x)])
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    cover = type("Cover", (), {"base": plate.vertices, "axis": axis, "distance": 100.0 + 0.1 * x,
                               "time_density": np.full(len(x), 1e-4)})()
    path, _ = rim_blend.separate_pieces(plate_path, rim_blend.off_part_pieces(plate_path, 10.0))
    spray = velocity_adapted_path(path, plate, cover_at_vertices(cover, plate.vertices), cover)
    step = np.linalg.norm(np.diff(path.points, axis=0), axis=1)
    joins = np.flatnonzero(step == 0)
    assert len(joins) > 10
    gun_step = np.linalg.norm(np.diff(spray.gun_position, axis=0), axis=1)
    assert gun_step[joins].max() < 1e-9
    # points beside the part still take the cover's guns around their own position
    far = ~path.on_surface & (np.abs(path.points[:, 0]) > 50.0)
    np.testing.assert_allclose(spray.distance[far], cover_at_vertices(cover, path.points[far]).distance, rtol=1e-12)


def test_spiral_blend_keeps_the_speeds_beside_the_part_within_the_factor_of_the_full_spray_speed(tmp_path, taichi_cpu):
    # The closing loop of a spiral speeds up to 1 / CLOSING_WEIGHT_MIN = 2x the path's speed to lay less
    # (patterns._spiral); before, the blend's range was widened from that speed, so the gun ran beside the
    # part at 4x (the sphere spiral of scenes/spray_path_spiral.yaml: 6,000 mm/s for a 1,500 mm/s path).
    import json

    from scene_helpers import base_scene, run_cli, write_scene

    from spraytaichi.paths.patterns import CLOSING_WEIGHT_MIN

    scene = base_scene(tasks=[{"spray_path": {"pattern": "contour_parallel", "spiral": True, "spacing_mm": 10,
                                              "method": "constant", "standoff_mm": 100}}],
                       output={"images": [], "csv": False})
    out = tmp_path / "spiral"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out, "--quiet"]) == 0
    path = json.loads((out / "report.json").read_text())["tasks"][0]["path"]
    speed = 300.0 / (0.02 * 10.0)  # V_T zeta / (h omega), sticking 1
    assert path["rim_blend"] == "auto: on" and path["rim_blend_pieces"] > 0
    slowest, fastest = path["rim_blend_speed_on_part_mm_s"]
    assert slowest == pytest.approx(speed, rel=1e-9) and 1.5 * speed < fastest <= speed / CLOSING_WEIGHT_MIN * (1 + 1e-9)
    assert path["rim_blend_speed_range_mm_s"] == pytest.approx([speed / 2.0, 2.0 * speed], rel=1e-9)
    assert path["rim_blend_speed_beside_max_mm_s"] <= 2.0 * speed * (1 + 1e-9)
