"""The pybullet robot cell: URDF forward kinematics, collision and distance queries against closed forms."""

import numpy as np
import pytest
from helpers import grid_plane

from spraytaichi.errors import RobotError
from spraytaichi.robot.joint_path import solve_joint_path
from spraytaichi.robot.kinematics import irb4600, spray_tcp_poses
from spraytaichi.robot.urdf import write_urdf
from spraytaichi.robot.world import RobotWorld, convex_parts
from spraytaichi.surface.mesh import Surface


def translation(x, y, z):
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


@pytest.fixture(scope="module")
def robot():
    return irb4600()


@pytest.fixture(scope="module")
def plate():
    """A 100 x 100 mm plate (z = 0 in its frame, normal +z), 10 mm grid."""
    return Surface(*grid_plane(100.0, 10.0))


@pytest.fixture(scope="module")
def world(robot, plate):
    # plate centred under the gun at height 1.3 m: the gun's underside (1.570 - 0.045) is 0.225 m above it
    with RobotWorld(robot, plate, translation(1.50, 0.0, 1.30)) as w:
        yield w


def test_pybullet_fk_matches_fk(robot, world):
    q = np.random.default_rng(0).uniform(robot.lower, robot.upper, (2000, 6))
    F = robot.fk(q)
    position = max(np.abs(world.pybullet_fk(qi)[:3, 3] - Fi[:3, 3]).max() for qi, Fi in zip(q, F))
    rotation = max(np.abs(world.pybullet_fk(qi)[:3, :3] - Fi[:3, :3]).max() for qi, Fi in zip(q[:200], F))
    assert position < 1e-6  # pybullet stores poses in float32: ~1e-7 m at 2 m
    assert rotation < 1e-5


def test_distances_at_zero_are_the_solid_gaps(world):
    d = world.distances(np.zeros(6))
    assert np.isclose(d["workpiece"], 1.570 - 0.045 - 1.30, atol=1e-6)  # gun underside to plate top
    assert np.isclose(d["floor"], 0.495 - 0.05 - 0.225, atol=1e-6)  # link_1 box bottom; the base is exempt
    assert np.isclose(d["self"], 0.045, atol=1e-6)  # wrist cylinder (r 0.09) to gun end (0.135 from it)
    assert np.isclose(world.min_distance(np.zeros(6)), 0.045, atol=1e-6)
    assert not world.collides(np.zeros(6))


def test_floor_and_workpiece_penetration(robot, world, plate):
    # joint 2 at 90 deg: the forearm points down, the gun tip reaches z = 0.495 - 0.960 - 0.135 - 0.25
    q = np.array([0.0, np.pi / 2, 0.0, 0.0, 0.0, 0.0])
    assert np.isclose(world.distances(q)["floor"], -0.85, atol=1e-6)
    assert world.collides(q)
    world.set_workpiece_pose(translation(1.50, 0.0, 1.55))  # plate 25 mm into the gun
    try:
        assert np.isclose(world.distances(np.zeros(6))["workpiece"], -0.025, atol=1e-6)
        assert world.collides(np.zeros(6))
        assert world.first_collision(np.zeros((1, 6))) == (0, 1)
    finally:
        world.set_workpiece_pose(translation(1.50, 0.0, 1.30))
    assert not world.collides(np.zeros(6))


def test_self_collision_with_a_gun_pointing_back(plate):
    tool = translation(-0.6, 0.0, 0.0)  # a "gun" running back through the wrist and the forearm
    with RobotWorld(irb4600(tool), plate, translation(3.0, 0.0, 0.5)) as w:
        assert w.distances(np.zeros(6))["self"] < 0
        assert w.collides(np.zeros(6))


def test_first_collision_agrees_with_collides(robot, world):
    q = np.random.default_rng(1).uniform(robot.lower, robot.upper, (400, 6))
    exact = np.array([world.collides(qi) for qi in q])
    assert 0.05 < exact.mean() < 0.95
    culled = np.array([world.first_collision(qi[None])[0] == 0 for qi in q])
    assert (culled == exact).all()
    order = np.random.default_rng(2).permutation(len(q))
    index, visited = world.first_collision(q, order)
    first = int(np.argmax(exact[order]))
    assert index == order[first] and visited == first + 1


def test_min_distances_agree_with_min_distance(robot, world):
    q = np.random.default_rng(3).uniform(robot.lower, robot.upper, (200, 6))
    for cap in (0.03, 0.3):  # the wrist-gun gap is a constant 0.045: below 0.3, above 0.03
        exact = np.array([world.min_distance(qi, cap) for qi in q])
        assert np.allclose(world.min_distances(q, cap), exact, atol=1e-9)
        assert (exact <= cap).all() and (exact < 0).any()
        assert (exact == cap).any() == (cap == 0.03)


def test_joint_path_with_world_collisions(robot):
    # a raster 0.30 m above a 400 x 400 mm plate in front of the robot: collision free
    V, F = grid_plane(400.0, 20.0)
    pose = translation(1.40, 0.0, 0.40)
    xs = np.linspace(-0.2, 0.2, 21)
    points = np.array([(x, y, 0.30) for i, y in enumerate(np.linspace(-0.2, 0.2, 11))
                       for x in (xs if i % 2 == 0 else xs[::-1])]) + pose[:3, 3]
    T = spray_tcp_poses(points, np.tile([0.0, 0.0, -1.0], (len(points), 1)))
    with RobotWorld(robot, Surface(V, F), pose) as w:
        path = solve_joint_path(robot, T, collision=w)
        assert path.feasible and path.collision_checks == len(T)
        assert min(w.min_distance(q) for q in path.q[::20]) > 0
        # lift the plate into the path: the planner names a colliding pose
        w.set_workpiece_pose(translation(1.40, 0.0, 0.70))
        path = solve_joint_path(robot, T, collision=w)
        assert not path.feasible and path.reason.startswith("collision")
        assert w.collides(solve_joint_path(robot, T).alternatives[path.branch][path.failed_index])


def test_worlds_do_not_clash(robot, plate):
    far = RobotWorld(robot, plate, translation(3.0, 0.0, 0.5))
    near = RobotWorld(robot, plate, translation(1.50, 0.0, 1.55))
    try:
        assert far.client != near.client
        assert near.collides(np.zeros(6)) and not far.collides(np.zeros(6))
    finally:
        far.close()
        near.close()


def test_convex_parts_cover_the_mesh():
    V, F = grid_plane(400.0, 10.0)
    parts = convex_parts(V / 1000.0, F, thickness_m=0.004)
    assert 2 <= len(parts) <= 64
    points = np.concatenate(parts)
    assert np.isclose(points[:, 2].min(), -0.004) and np.isclose(points[:, 2].max(), 0.0)
    assert np.allclose(points[:, :2].min(axis=0), -0.2) and np.allclose(points[:, :2].max(axis=0), 0.2)


def test_sphere_cover_contains_every_solid(robot):
    from spraytaichi.robot.urdf import collision_solids, sphere_cover, sphere_cover_at_configuration

    frame, centres, radii = sphere_cover(robot, spacing=0.1)
    names = {"base_link": 0, "gun": 6, **{f"link_{i}": i for i in range(1, 7)}}
    rng = np.random.default_rng(4)
    for solid in collision_solids(robot):
        # random points inside the solid, in its link frame
        u = rng.uniform(-1.0, 1.0, (2000, 3))
        if solid.shape == "box":
            local = u * np.asarray(solid.size) / 2
        else:
            angle, radius = np.pi * u[:, 0], solid.radius * np.sqrt(np.abs(u[:, 1]))
            local = np.column_stack([radius * np.cos(angle), radius * np.sin(angle), u[:, 2] * solid.length / 2])
        points = local @ solid.pose[:3, :3].T + solid.pose[:3, 3]
        mine = frame == names[solid.link]
        gap = np.linalg.norm(points[:, None] - centres[mine][None], axis=2) - radii[mine][None]
        assert (gap.min(axis=1) <= 1e-12).all(), solid.link
    assert radii.max() <= np.sqrt(3) * 0.1 / 2 + 0.03
    # placed at q: the nozzle slice (0.22 .. 0.25 m) is centred 0.235 m along the flange x axis
    q = np.array([0.3, 0.2, -0.1, 0.5, 0.7, 1.1])
    placed, _ = sphere_cover_at_configuration(robot, q)
    flange = robot.fk(q)
    nozzle = np.flatnonzero((frame == 6) & np.isclose(np.linalg.norm(centres, axis=1), 0.235))
    assert len(nozzle) == 1
    assert np.allclose(placed[nozzle[0]], flange[:3, 3] + 0.235 * flange[:3, 0], atol=1e-12)


def test_urdf_files(robot, plate, tmp_path):
    path = write_urdf(robot, tmp_path / "arm.urdf")
    assert path.read_text().count("<joint ") == 8
    with RobotWorld(robot, plate, translation(3, 0, 0.5), urdf_path=path) as w:
        q = np.array([0.1, 0.2, -0.3, 0.4, 0.5, 0.6])
        assert np.allclose(w.pybullet_fk(q), robot.fk(q), atol=1e-6)
    # a hand-edited URDF (bigger gun) is loaded as it is, without the capsule culling of urdf.py's solids
    edited = tmp_path / "edited.urdf"
    edited.write_text(path.read_text().replace('radius="0.045"', 'radius="0.3"'))
    with RobotWorld(robot, plate, translation(1.50, 0.0, 1.30), urdf_path=edited) as w:
        assert np.isclose(w.distances(np.zeros(6))["workpiece"], 1.570 - 0.3 - 1.30, atol=1e-6)
        assert w.first_collision(np.zeros((1, 6))) == (0, 1)  # the fat gun reaches 30 mm into the plate
    with pytest.raises(RobotError, match="does not exist"):
        RobotWorld(robot, plate, np.eye(4), urdf_path=tmp_path / "missing.urdf")
    with pytest.raises(RobotError, match="folder"):
        write_urdf(robot, tmp_path / "no_such_folder" / "arm.urdf")
    with pytest.raises(RobotError, match="rigid"):
        RobotWorld(robot, plate, np.diag([2.0, 1.0, 1.0, 1.0]))


@pytest.mark.slow
def test_small_hood_raster_joint_path_end_to_end(robot, tmp_path):
    """The small hood (780 x 850 x 100 mm) 1.4 m in front of the robot, a 62 x 60 raster 0.2 m above it:
    a collision-free joint path whose every pose pybullet confirms, and its RAPID module."""
    from spraytaichi.io.rapid import write_rapid_module
    from spraytaichi.robot.rapid import rapid_module_text
    from spraytaichi.surface.shapes import make_shape

    hood = make_shape("hood_small", edge_mm=10)
    pose = translation(1.4, 0.0, 0.35)
    xs, ys = np.linspace(-0.39, 0.39, 60), np.linspace(-0.42, 0.42, 62)
    top = hood.vertices[:, 2].max() / 1000.0
    points = np.array([(x, y, top + 0.2) for i, y in enumerate(ys) for x in (xs if i % 2 == 0 else xs[::-1])])
    tcp = spray_tcp_poses(points + pose[:3, 3], np.tile([0.0, 0.0, -1.0], (len(points), 1)))
    with RobotWorld(robot, Surface(hood.vertices, hood.faces), pose) as w:
        path = solve_joint_path(robot, tcp, collision=w)
        assert path.feasible and path.collision_checks == len(tcp)
        assert not any(w.collides(q) for q in path.q)
        clearance = w.min_distances(path.q, 0.5)
        assert clearance.min() > 0
    assert np.abs(robot.tcp_fk(path.q) - tcp).max() < 1e-9
    times = np.arange(len(tcp)) * 0.013  # 13 mm steps at 1 m/s
    text = write_rapid_module(tmp_path / "hood.mod", rapid_module_text(path.q, times)).read_text()
    assert text.count("[9E9,9E9,9E9,9E9,9E9,9E9]") == len(tcp)
