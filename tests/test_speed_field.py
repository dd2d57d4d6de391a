"""spray_path method interval with the gun speed field from the robot (end of thesis Sec. 3.6.1): the Eq. 3.8
speeds of a first isotropic path clipped to the robot's joint-speed limits along it, and the interval
omega = 1 / (v t_M) (Eq. 3.9) growing where the robot holds the gun back."""

from types import SimpleNamespace

import numpy as np
import pytest

from spraytaichi.errors import PathError
from spraytaichi.paths import interval as planner
from spraytaichi.paths.patterns import direction_parallel
from spraytaichi.paths.spray_path import cover_at_vertices, velocity_adapted_path
from spraytaichi.paths.tool_path import spray_tool_path
from spraytaichi.robot.kinematics import irb4600
from spraytaichi.robot.speed_limits import path_speed_limits
from spraytaichi.surface.mesh import Surface
from spraytaichi.surface.shapes import make_shape
from spraytaichi.tasks.relaxation import pose_matrix

T_M = 1e-4  # s/mm^2: with 10 mm isolines Eq. 3.8 asks 1 / (10 * 1e-4) = 1000 mm/s everywhere
NEAR_REACH = pose_matrix((1.9, 0.0, 0.2), (0.0, 0.0, 0.0))  # the plate's far side near the IRB 4600's reach


@pytest.fixture(scope="module")
def plate_path(taichi_cpu):
    """A 200 x 200 mm plate, a cover of constant t_M at 100 mm, its first isotropic path (10 mm) and
    that path with the cover's gun poses."""
    shape = make_shape("plane", edge_mm=6.0)
    plate = Surface(shape.vertices, shape.faces, given_normals=shape.normals, boundary_sides=shape.boundary_sides,
                    name="plane")
    cover = SimpleNamespace(base=plate.vertices, axis=plate.vertex_normals, distance=np.full(plate.n_vertices, 100.0),
                            time_density=np.full(plate.n_vertices, T_M))
    guns = cover_at_vertices(cover, plate.vertices)
    first = direction_parallel(plate, "boundary_lower", 10.0)
    return plate, guns, first, velocity_adapted_path(first, plate, guns)


def test_the_robot_limits_part_of_the_path_near_its_reach_and_the_interval_grows_there(plate_path):
    plate, guns, first, spray = plate_path
    robot = irb4600()
    tool_path = spray_tool_path(spray, n_poses=800)
    limits = path_speed_limits(robot, NEAR_REACH[None] @ tool_path.poses, tool_path.arc_mm)
    upper = planner.path_speed_limit(first, spray, tool_path.arc_mm, limits.speed_mm_s)
    # on a plate the surface point moves with the gun: the field's limit is the gun's, by arc length
    np.testing.assert_allclose(upper, np.interp(planner.gun_arc_length(spray), tool_path.arc_mm, limits.speed_mm_s))
    wanted = spray.speed * first.spray_weight
    np.testing.assert_allclose(wanted, 1000.0, rtol=1e-9)
    speed = planner.speed_field_from_limits(first, wanted, plate.vertices, (200.0, 2000.0), upper)
    on = first.on_surface
    limited = on & (upper < 1000.0)
    share = limited.sum() / on.sum()
    assert 0.1 < share < 0.9, share  # the robot limits a part of the path, not all of it
    omega = planner.interval_from_speed(speed, guns.time_density)
    # Eq. 3.9: omega = 1 / (v t_M); 10 mm where the robot follows, wider where it cannot
    tree_gap = np.linalg.norm(plate.vertices[:, None, :2] - first.points[None, limited, :2], axis=2).min(axis=1)
    free = tree_gap > 30.0
    np.testing.assert_allclose(omega[free], 10.0, rtol=1e-9)
    assert omega.max() > 12.0
    # independent check: at the plate's slowest vertex the limit from the inverse Jacobian, J^-1 [v t; 0]
    # (t the line direction +-x, orientation fixed), sets the interval 1 / (v_J t_M)
    slowest = int(np.argmax(omega))
    pose = int(np.argmin(np.linalg.norm(tool_path.positions - (plate.vertices[slowest] + [0, 0, 100.0]), axis=1)))
    rates = np.linalg.solve(robot.jacobian(limits.q[pose], tcp=True), np.r_[1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    v_jacobian = (robot.max_speed / np.maximum(np.abs(rates) * 1e-3, 1e-300)).min()
    assert omega[slowest] == pytest.approx(1.0 / (v_jacobian * T_M), rel=0.05)
    # and the isolines follow: where omega > 12 mm the path's own gaps (mean to the neighbour lines) are omega
    path = planner.interval_path(plate, omega, planner.rim_interval(plate, omega))
    at = planner.at_path(path, plate.faces, omega)
    wide = path.on_surface & (at > 12.0)
    assert wide.sum() > 100
    np.testing.assert_allclose(np.median(path.interval[wide] / at[wide]), 1.0, atol=0.01)
    assert np.percentile(np.abs(path.interval[wide] / at[wide] - 1.0), 95) < 0.04


def test_per_point_upper_limits_below_min_win_and_bad_ones_are_named(plate_path):
    plate, _, first, _ = plate_path
    wanted = np.full(len(first), 1000.0)
    upper = np.where(first.points[:, 0] > 0, 150.0, 5000.0)  # half the plate below min 200
    speed = planner.speed_field_from_limits(first, wanted, plate.vertices, (200.0, 800.0), upper)
    x = plate.vertices[:, 0]
    np.testing.assert_allclose(speed[x > 30], 150.0)
    np.testing.assert_allclose(speed[x < -30], 800.0)
    with pytest.raises(PathError, match=r"per-point speed limits must be \(k,\)"):
        planner.speed_field_from_limits(first, wanted, plate.vertices, (200.0, 800.0), upper[:-1])


def robot_scene(pose_xyz_m, cover_spacing_mm: float = 14.0) -> dict:
    """A 200 x 200 mm plate at 0.05 mm: a cover, then method interval with user limits [100, 2000] mm/s and
    with the same range and the IRB 4600's limits, the plate at pose_xyz_m in the robot base frame."""
    from scene_helpers import base_scene

    # the rim blend off on both paths: the test compares their speed fields (a blend would let the user-limits
    # path run slower beside the part, within its limits, and not the robot path, which keeps it off)
    path = {"pattern": "direction_parallel", "seed_curve": "boundary_lower", "spacing_mm": 10, "method": "interval",
            "rim_blend": False}
    return base_scene(
        name="speed-field-plate", workpiece={"shape": "plane", "size_mm": [200, 200], "edge_mm": 6},
        target={"kind": "constant", "thickness_mm": 0.05},
        tasks=[{"cover": {"distance_mm": {"desired": 100, "min": 50, "max": 130}, "spacing_mm": cover_spacing_mm,
                          "weights": {"error": 1, "distance": 20, "time": 20, "regular": 0.008}}},
               {"spray_path": {**path, "speed_limits_mm_s": [100, 2000]}},
               {"spray_path": {**path, "speed_field": {"workpiece_pose": {"xyz_m": list(pose_xyz_m)}, "n_poses": 1500,
                                                       "speed_range_mm_s": [100, 2000]}}}],
        output={"images": [], "csv": True})


def test_scene_speed_field_from_the_robot_through_the_cli(tmp_path, taichi_cpu):
    """The plate near the robot's reach: the robot holds the gun below the Eq. 3.8 speed (~600 mm/s) on part of
    the path, speed_limits.csv says where, the interval there grows, and the coating inside the band stays."""
    import json

    from scene_helpers import run_cli, write_scene

    out = tmp_path / "result"
    assert run_cli(["run", write_scene(tmp_path, robot_scene((1.9, 0.0, 0.2))), "--out", out, "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    _, user, robot = report["tasks"]
    facts = robot["path"]["robot_speed_limits"]
    assert 0.02 < facts["robot_limited_fraction"] < 0.5, facts
    assert facts["lowest_limit_mm_s"] < facts["eq38_speed_range_mm_s"][0]
    assert sum(facts["limited_fraction_by_joint"].values()) == pytest.approx(facts["robot_limited_fraction"])
    table = np.genfromtxt(out / "03_spray_path" / "speed_limits.csv", delimiter=",", names=True)
    by_range = np.clip(table["eq38_speed_mm_s"], 100.0, 2000.0)
    np.testing.assert_allclose(table["speed_mm_s"], np.minimum(by_range, table["robot_limit_mm_s"]))
    np.testing.assert_array_equal(table["robot_limited"] > 0, table["robot_limit_mm_s"] < by_range)
    assert set(np.unique(table["limiting_joint"])) <= {0, 1, 2, 3, 4, 5, 6}
    # Eq. 3.9: slower where the robot limits, so wider isolines there; without the robot nothing limits
    assert robot["path"]["vertex_interval_max_mm"] > 1.05 * user["path"]["vertex_interval_max_mm"]
    assert robot["path"]["speed_min_mm_s"] < user["path"]["speed_min_mm_s"]
    assert robot["metrics"]["interior"]["rmse_percent"] <= 1.05 * user["metrics"]["interior"]["rmse_percent"]


def test_a_first_path_out_of_the_robots_reach_fails_naming_the_pose(tmp_path, capsys, taichi_cpu):
    from scene_helpers import assert_failed_cleanly, run_cli, write_scene

    out = tmp_path / "result"
    assert run_cli(["run", write_scene(tmp_path, robot_scene((3.5, 0.0, 0.5))),
                    "--out", out]) == 2
    assert_failed_cleanly(tmp_path, out, capsys,
                          r"tasks\.2\.spray_path\.speed_field: the first isotropic path is not feasible for the robot "
                          r"at workpiece_pose \{xyz_m: \[3\.5, 0\.0, 0\.5\].*\(pose \d+ of \d+: gun at \[.*\] mm in the "
                          r"workpiece frame, .* m in the base frame\): .*unreachable")


@pytest.mark.parametrize("keys, pattern", [
    ({"method": "velocity", "speed_field": {"workpiece_pose": {"xyz_m": [1, 0, 0]}, "speed_range_mm_s": [100, 500]}},
     r"'speed_field' only applies to method 'interval', not 'velocity'"),
    ({"method": "interval", "speed_mm_s": 300,
      "speed_field": {"workpiece_pose": {"xyz_m": [1, 0, 0]}, "speed_range_mm_s": [100, 500]}}, r"not several"),
    ({"method": "interval", "speed_field": {"workpiece_pose": {"xyz_m": [1, 0, 0]}, "speed_range_mm_s": [500, 100]}},
     r"speed_range_mm_s must be \[min, max\] with min <= max"),
    ({"method": "interval", "speed_field": {"speed_range_mm_s": [100, 500]}}, r"workpiece_pose\s+Field required"),
])
def test_speed_field_keys_are_checked(keys, pattern):
    from pydantic import ValidationError

    from spraytaichi.scene import SprayPathTask

    with pytest.raises(ValidationError, match=pattern):
        SprayPathTask(**keys)


def test_the_lower_envelope_of_a_step_is_closed_form_and_never_above_the_field():
    """A speed step 900 -> 300 mm/s at x = 0 on a 1 mm grid: the erosion over radius r is 300 from x = -r on,
    so the envelope is 300 on x >= 0 (every ball there sees only eroded 300s), 900 for x < -2r (nothing slow
    within 2r), monotone in between, and nowhere above the field; a constant field stays itself."""
    x, y = np.meshgrid(np.arange(-100.0, 101.0), np.arange(-20.0, 21.0))
    vertices = np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])
    speed = np.where(vertices[:, 0] < 0, 900.0, 300.0)
    radius = 15.0
    envelope = planner.speed_lower_envelope(vertices, speed, radius)
    assert (envelope <= speed).all()
    at = vertices[:, 0]
    np.testing.assert_allclose(envelope[at >= 0], 300.0, rtol=1e-12)
    np.testing.assert_allclose(envelope[at < -2 * radius], 900.0, rtol=1e-12)
    row = envelope[np.abs(vertices[:, 1]) < 0.5]  # y = 0, x = -100..100
    assert (np.diff(row) <= 1e-9).all()
    between = row[(np.arange(-100, 101) > -2 * radius) & (np.arange(-100, 101) < -1)]
    assert (between < 900.0).all() and (between > 300.0).all()
    np.testing.assert_allclose(planner.speed_lower_envelope(vertices, np.full(len(vertices), 640.0), radius), 640.0,
                               rtol=1e-12)
    # a random field: still never above it, and with weights by area too
    rng = np.random.default_rng(3)
    noisy = rng.uniform(100.0, 1000.0, len(vertices))
    assert (planner.speed_lower_envelope(vertices, noisy, 7.0, rng.uniform(0.5, 2.0, len(vertices))) <= noisy).all()
    with pytest.raises(PathError, match="radius must be a positive length"):
        planner.speed_lower_envelope(vertices, speed, 0.0)


def test_the_enveloped_field_equals_a_constant_limit_and_stays_below_a_varying_one(plate_path):
    plate, _, first, _ = plate_path
    wanted = np.full(len(first), 1000.0)
    # a constant robot limit below the range: the field is that limit, as without the envelope
    speed = planner.enveloped_speed_field(first, wanted, plate, (200.0, 2000.0), np.full(len(first), 600.0), 20.0)
    np.testing.assert_allclose(speed, 600.0, rtol=1e-12)
    # a step in the limit: never above the limits carried to the vertices, and equal to them far from the step
    upper = np.where(first.points[:, 0] > 0, 400.0, 5000.0)
    speed = planner.enveloped_speed_field(first, wanted, plate, (200.0, 2000.0), upper, 20.0)
    carried = planner.carry_to_vertices(first, np.minimum(np.minimum(upper, 2000.0), 1000.0), plate.vertices)
    assert (speed <= carried * (1 + 1e-12)).all()
    x = plate.vertices[:, 0]
    np.testing.assert_allclose(speed[x > 10], 400.0, rtol=1e-9)
    np.testing.assert_allclose(speed[x < -60], 1000.0, rtol=1e-9)


def test_over_limit_is_the_share_of_the_sprayed_length_above_the_limit(plate_path):
    from spraytaichi.tasks.speed_field import impact_length_per_point, over_limit

    plate, _, first, spray = plate_path
    planned = spray.speed * first.spray_weight  # 1000 mm/s in field units
    upper = np.where(first.points[:, 0] > 0, 0.5 * planned, 2.0 * planned)
    facts = over_limit(first, spray, upper)
    share = impact_length_per_point(first) * first.on_surface
    expected = share[first.on_surface & (first.points[:, 0] > 0)].sum() / share.sum()
    assert facts["over_limit_fraction"] == pytest.approx(expected, rel=1e-12)
    assert 0.4 < facts["over_limit_fraction"] < 0.6
    assert facts["lowest_limit_to_speed"] == pytest.approx(0.5)
    assert over_limit(first, spray, 2.0 * planned)["over_limit_fraction"] == 0.0


@pytest.mark.slow
def test_cad_panel_robot_speed_field_with_the_envelope_meets_the_interior_bar_at_two_placements(tmp_path, taichi_cpu):
    """scenes/cell_cad_panel_speed_field.yaml's robot tasks (the limits as their 100 mm lower envelope, the final
    path re-timed within the limits along it: hold), at the scene's placement and at a second one nobody tuned
    for: issue 12's bar, interior rmse within 0.5 %, as planned and as the robot holds the path. Measured
    2026-12-18 with hold: 0.415 % / 1.69 % and 0.348 % / 1.18 % inside, planned and held alike, nothing over the
    limits (without hold: planned 0.411 % / 1.21 % and 0.347 % / 1.18 %, but 2.1 % and 1.8 % of the final path
    over its limits, and held 0.937 % / 10.3 % and 0.574 % / 4.17 %)."""
    import yaml
    from scene_helpers import REPO

    from spraytaichi.runner import run_scene

    scene = yaml.safe_load((REPO / "scenes" / "cell_cad_panel_speed_field.yaml").read_text())
    scene["output"] = {"images": [], "csv": False}
    cover, _, here, there = scene["tasks"]
    scene["tasks"] = [cover, here, there]
    report = run_scene(REPO / "scenes" / "cell_cad_panel_speed_field.yaml", tmp_path / "out", quiet=True,
                       scene_data=scene)
    for task in report["tasks"][1:]:
        facts = task["path"]["robot_speed_limits"]
        assert facts["envelope_radius_mm"] == 100.0
        assert task["metrics"]["interior"]["rmse_percent"] <= 0.5, task["metrics"]["interior"]
        assert facts["final_path"]["over_limit_fraction"] < 0.03, facts["final_path"]
        assert task["metrics"]["held"]["interior"]["rmse_percent"] <= 0.5, task["metrics"]["held"]


def test_the_envelope_does_not_depend_on_the_query_chunks(monkeypatch):
    rng = np.random.default_rng(5)
    vertices = np.column_stack([rng.uniform(0, 200, 1500), rng.uniform(0, 100, 1500), np.zeros(1500)])
    speed = rng.uniform(200.0, 900.0, 1500)
    whole = planner.speed_lower_envelope(vertices, speed, 25.0)
    monkeypatch.setattr(planner, "ENVELOPE_CHUNK", 97)
    np.testing.assert_array_equal(planner.speed_lower_envelope(vertices, speed, 25.0), whole)


def straight_pass(steps_mm: np.ndarray, speed_mm_s: float = 500.0):
    """A SprayPath along the x axis of the plane z = 0 (k points at the given steps, centred on x = 0), the gun
    100 mm above spraying down at speed_mm_s, 10 mm interval."""
    from spraytaichi.paths.spray_path import SprayPath

    x = np.r_[0.0, np.cumsum(steps_mm)] - np.sum(steps_mm) / 2
    k = len(x)
    points = np.c_[x, np.zeros(k), np.zeros(k)]
    return SprayPath(points=points, gun_position=points + [0.0, 0.0, 100.0],
                     gun_direction=np.tile([0.0, 0.0, -1.0], (k, 1)), distance=np.full(k, 100.0),
                     speed=np.full(k, speed_mm_s), impact_move=np.ones(k - 1, bool), segment=np.zeros(k, np.int64),
                     interval=np.full(k, 10.0), time_density=np.full(k, 1.0 / (10.0 * speed_mm_s)))


def test_held_speeds_keep_within_the_limits_and_lay_the_planned_coating_along_the_pass():
    """Two points of a pass at half the robot's speed (a kink of the gun's path): capped there, the gun dwells
    and overcoats by 12 %; held_speeds takes the time back beside them and the coating (the gun's own flux,
    summed over path_guns, an independent reference) stays the planned one within 0.5 %, on the pass and
    beside it, with the speeds within the limits and unchanged beyond two footprint radii."""
    from spraytaichi.deposition.gun import GunModel
    from spraytaichi.paths.spray_path import path_guns

    gun = GunModel()
    spray = straight_pass(np.tile([0.6, 4.4, 2.0], 140))  # irregular steps, as isolines across long triangles
    x = spray.points[:, 0]
    upper = np.full(len(x), 5000.0)
    dips = [int(np.argmin(np.abs(x))), int(np.argmin(np.abs(x - 25.0)))]
    upper[dips] = 250.0
    weight = np.ones(len(x))
    held = planner.held_speeds(spray, weight, upper, gun, 100.0, 1500.0)
    capped = planner.capped_speeds(spray, weight, upper)
    np.testing.assert_array_equal(capped, np.minimum(500.0, upper))
    assert (held <= np.minimum(upper, 1500.0) * (1 + 1e-12)).all()
    np.testing.assert_allclose(held[dips], 250.0, rtol=1e-12)
    reach = gun.footprint_radius(100.0)
    far = (x < -2 * reach) | (x > 25.0 + 2 * reach)
    np.testing.assert_array_equal(held[far], 500.0)

    def coating(speed, offset_mm):
        guns = path_guns(planner.with_speeds(spray, speed))
        probes = np.c_[np.linspace(-120.0, 145.0, 266), np.full(266, offset_mm), np.zeros(266)]
        up = np.broadcast_to([0.0, 0.0, 1.0], guns.positions.shape)
        return np.array([gun.flux(guns.positions, guns.directions, np.broadcast_to(probe, guns.positions.shape), up)
                         @ guns.times for probe in probes])

    for offset in (0.0, 15.0):
        planned = coating(spray.speed, offset)
        assert np.abs(coating(capped, offset) / planned - 1.0).max() > 0.08
        assert np.abs(coating(held, offset) / planned - 1.0).max() < 0.005


def test_held_speeds_leave_a_path_within_its_limits_alone_and_name_bad_limits():
    from spraytaichi.deposition.gun import GunModel

    spray = straight_pass(np.full(50, 2.0))
    held = planner.held_speeds(spray, np.ones(51), np.full(51, 500.0), GunModel(), 100.0, 1500.0)
    np.testing.assert_array_equal(held, spray.speed)
    # points a rim blend switched off (weight 0, infinite speed) spray nothing and need no limit
    weight = np.r_[np.zeros(10), np.ones(41)]
    off = planner.with_speeds(spray, np.where(weight > 0, 500.0, np.inf))
    upper = np.where(np.arange(51) == 20, 250.0, 5000.0)
    held = planner.held_speeds(off, weight, upper, GunModel(), 100.0, 1500.0)
    assert np.isinf(held[:10]).all() and np.isfinite(held[10:]).all()
    assert held[20] == pytest.approx(250.0) and (held[10:] <= 1500.0).all()
    with pytest.raises(PathError, match="one positive limit per path point"):
        planner.held_speeds(spray, np.ones(51), np.full(50, 500.0), GunModel(), 100.0, 1500.0)


def test_bounded_least_squares_agrees_with_scipy():
    from scipy.optimize import lsq_linear

    rng = np.random.default_rng(11)
    for _ in range(5):
        matrix = rng.normal(size=(40, 15))
        rhs = rng.normal(size=40)
        lower = rng.normal(size=15)
        expected = lsq_linear(matrix, rhs, bounds=(lower, np.inf), method="bvls", tol=1e-14).x
        np.testing.assert_allclose(planner.bounded_least_squares(matrix, rhs, lower), expected, atol=1e-9)


def test_line_ripple_follows_the_closed_form_of_a_narrow_gaussian_footprint():
    """Parallel passes omega apart under a Gaussian footprint of sigma s on the plane: the first harmonic
    dominates, so (max - min) / mean = 4 exp(-2 pi^2 s^2 / omega^2); a 6 deg gun at 100 mm is nearly flat."""
    import math

    from spraytaichi.deposition.gun import GunModel

    gun = GunModel(opening_angle=math.radians(6.0))
    sigma = 100.0 * math.tan(gun.sigma)
    for omega in (6.0, 8.0):
        expected = 4.0 * math.exp(-2.0 * math.pi**2 * sigma**2 / omega**2)
        assert planner.line_ripple(gun, 100.0, omega) == pytest.approx(expected, rel=0.02)
    widest = planner.widest_even_interval(gun, 100.0, 0.02)
    assert widest == pytest.approx(math.pi * sigma * math.sqrt(2.0 / math.log(4.0 / 0.02)), rel=0.01)


def test_the_report_gives_the_coating_as_the_robot_holds_the_path(tmp_path, taichi_cpu):
    """The plate near the robot's reach (robot_scene): with the planned speeds the robot must slow down on
    5 % of the final path; metrics.held, the path at the speeds it holds, coats the whole part worse than
    planned. With hold the path is re-timed within the limits: nothing is over them, held is the plan, and
    the held coating is better than without hold. A range that keeps the gun at a third of the speed the
    target needs widens the interval past what the footprint evens out, and the task warns."""
    from scene_helpers import run_cli, write_scene

    scene = robot_scene((1.9, 0.0, 0.2))
    scene["output"] = {"images": [], "csv": False}
    cover, _, planned = scene["tasks"]
    held = {"spray_path": {**planned["spray_path"],
                           "speed_field": {**planned["spray_path"]["speed_field"], "hold": True}}}
    slow = {"spray_path": {**planned["spray_path"],
                           "speed_field": {**planned["spray_path"]["speed_field"], "speed_range_mm_s": [100, 200]}}}
    scene["tasks"] = [cover, planned, held, slow]
    out = tmp_path / "result"
    assert run_cli(["run", write_scene(tmp_path, scene), "--out", out, "--quiet"]) == 0
    import json

    _, without, with_hold, too_slow = json.loads((out / "report.json").read_text())["tasks"]
    final = without["path"]["robot_speed_limits"]["final_path"]
    assert final["over_limit_fraction"] > 0.01
    assert not without["metrics"]["held"]["same_as_planned"]
    assert without["metrics"]["held"]["rmse_percent"] > without["metrics"]["rmse_percent"] + 0.2
    assert without["metrics"]["held"]["spray_time_s"] > without["metrics"]["spray_time_s"]
    final = with_hold["path"]["robot_speed_limits"]["final_path"]
    assert final["over_limit_fraction"] == 0.0
    assert final["hold"]["planned_over_limit_fraction"] > 0.01
    assert with_hold["metrics"]["held"]["same_as_planned"]
    assert with_hold["metrics"]["held"]["rmse_percent"] == with_hold["metrics"]["rmse_percent"]
    assert with_hold["metrics"]["held"]["rmse_percent"] < without["metrics"]["held"]["rmse_percent"]
    assert without["path"]["robot_speed_limits"]["warnings"] == []
    (warning,) = too_slow["path"]["robot_speed_limits"]["warnings"]
    assert "cannot hold the speeds the target needs" in warning and "[100, 200] mm/s" in warning
