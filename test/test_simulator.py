"""Simulator: kinematics per control period, walls are solid, bumper, teleport, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rlga_ros.core.geometry import point_segment_distance
from rlga_ros.core.maps import Pose, load_map, parse_map
from rlga_ros.core.simulator import RobotConfig, SensorFrame, Simulator

BOX = parse_map(
    """\
format: rlga_map/1
name: box
walls:
  - points: [[0, 0], [6, 0], [6, 4], [0, 4]]
    closed: true
starts:
  - [1.0, 2.0, 0]
""",
    "box.yaml",
)

V = 0.1524


def test_straight_motion():
    sim = Simulator(BOX)
    f0 = sim.reset(Pose(1.0, 2.0, 0.0))
    assert isinstance(f0, SensorFrame) and f0.step == 0 and f0.time == 0.0 and not f0.bumper
    for _ in range(10):
        f = sim.step(V, 0.0)
    assert f.pose.x == pytest.approx(1.0 + V * 0.3 * 10, abs=1e-9)
    assert f.pose.y == pytest.approx(2.0, abs=1e-9)
    assert f.step == 10 and f.time == pytest.approx(3.0) and f.velocity == (V, 0.0)
    assert not f.bumper and f.ranges.shape == (16,)


def test_turning_one_period():
    sim = Simulator(BOX)
    sim.reset(Pose(3.0, 2.0, 0.2))
    f = sim.step(V, 0.5)
    assert f.pose.theta == pytest.approx(0.2 + 0.5 * 0.3, abs=1e-9)
    # on the arc: chord length close to v * T
    assert math.hypot(f.pose.x - 3.0, f.pose.y - 2.0) == pytest.approx(V * 0.3, rel=1e-3)
    f = sim.step(0.0, -0.8)
    assert f.pose.theta == pytest.approx(0.35 - 0.24, abs=1e-9)


def test_commands_clipped_and_rejected():
    sim = Simulator(BOX)
    sim.reset(Pose(3.0, 2.0, 0.0))
    f = sim.step(5.0, 9.0)
    assert f.velocity == (V, 0.8)
    f = sim.step(-5.0, -9.0)
    assert f.velocity == (-V, -0.8)
    for v, w in ((float("nan"), 0.0), (0.1, float("inf")), (float("-inf"), 0.0)):
        with pytest.raises(ValueError):
            sim.step(v, w)


def test_pushed_into_wall_bumper_and_no_tunnelling():
    sim = Simulator(BOX)
    f = sim.reset(Pose(5.0, 2.0, 0.0))  # 1 m from the east wall, heading into it
    bumps = []
    for _ in range(200):  # 60 s of pushing, far more than needed to reach the wall
        f = sim.step(V, 0.0)
        bumps.append(f.bumper)
        d = point_segment_distance([[f.pose.x, f.pose.y]], BOX.segments)[0]
        assert d >= 0.24 - 0.01
        assert f.pose.x < 6.0
    assert bumps[-1] and not bumps[0]
    # oblique push: slides along the wall instead of stopping or rotating
    f = sim.reset(Pose(5.5, 1.0, math.radians(30)))
    for _ in range(60):
        f = sim.step(V, 0.0)
        assert point_segment_distance([[f.pose.x, f.pose.y]], BOX.segments)[0] >= 0.23
    assert f.bumper and f.pose.y > 2.0 and f.pose.theta == pytest.approx(math.radians(30))
    # spinning in place while pushing into a corner never leaves the box
    f = sim.reset(Pose(5.6, 3.6, 0.7))
    for k in range(150):
        f = sim.step(V, 0.8 if k % 20 < 10 else -0.3)
        assert point_segment_distance([[f.pose.x, f.pose.y]], BOX.segments)[0] >= 0.23


def test_bumper_false_in_free_space_and_after_leaving_wall():
    sim = Simulator(BOX)
    f = sim.reset(Pose(3.0, 2.0, 0.0))
    for _ in range(20):
        f = sim.step(V, 0.0)
        assert not f.bumper
    sim.reset(Pose(5.5, 2.0, 0.0))
    for _ in range(30):
        f = sim.step(V, 0.0)
    assert f.bumper
    f = sim.step(-V, 0.0)  # backing off separates within the period, so it still touched
    f = sim.step(-V, 0.0)
    assert not f.bumper


def test_teleport_keeps_time_clears_bumper():
    sim = Simulator(BOX)
    sim.reset(Pose(5.5, 2.0, 0.0))
    for _ in range(30):
        f = sim.step(V, 0.0)
    assert f.bumper
    f = sim.teleport(Pose(2.0, 2.0, math.pi / 2))
    assert not f.bumper and f.step == 30 and f.time == pytest.approx(9.0)
    assert f.pose == Pose(2.0, 2.0, math.pi / 2) and f.velocity == (0.0, 0.0)
    assert f.ranges[0] == pytest.approx(2.0 - 0.24, abs=0.1)
    f = sim.step(V, 0.0)
    assert f.step == 31 and f.pose.y == pytest.approx(2.0 + V * 0.3, abs=1e-9) and f.pose.x == pytest.approx(2.0)
    with pytest.raises(ValueError, match="inside a wall"):
        sim.teleport(Pose(0.05, 2.0, 0.0))
    assert sim.sense().step == 31 and sim.step_count == 31 and sim.time == pytest.approx(9.3)


def test_determinism():
    world = load_map("training")
    rng = np.random.default_rng(4)
    cmds = [(V, float(w)) for w in rng.choice([-0.6, -0.2, 0.0, 0.2, 0.6], 300)]

    def run(seed):
        sim = Simulator(world, seed=seed)
        frames = [sim.reset()]
        for i, (v, w) in enumerate(cmds):
            frames.append(sim.step(v, w))
            if i == 150:
                frames.append(sim.teleport(world.starts[2]))
        return frames

    a, b, c = run(7), run(7), run(8)
    assert all(x.pose == y.pose and np.array_equal(x.ranges, y.ranges) and x.bumper == y.bumper for x, y in zip(a, b))
    assert any(not np.array_equal(x.ranges, y.ranges) for x, y in zip(a, c))
    # reset with the same seed reproduces a fresh simulator exactly
    sim = Simulator(world, seed=7)
    sim.step(V, 0.3)
    f = sim.reset(seed=7)
    assert np.array_equal(f.ranges, a[0].ranges)


def test_reset_default_start_and_robot_config_validation():
    world = load_map("test")
    sim = Simulator(world)
    assert sim.reset().pose == world.starts[0]
    with pytest.raises(ValueError, match="substeps"):
        RobotConfig(substeps=0).validate()
    with pytest.raises(ValueError, match="radius"):
        RobotConfig(radius=float("nan")).validate()


@pytest.mark.parametrize("name", ["training", "test"])
def test_shipped_starts_sense_right_wall(name):
    world = load_map(name)
    sim = Simulator(world, seed=0)
    for p in world.starts:
        r = sim.teleport(p).ranges
        assert 0.25 <= r[12] <= 0.75 or 0.25 <= min(r[11], r[13]) <= 0.75, (p, r[10:15])
        assert not sim.sense().bumper


def test_fast_physics_path_is_bit_identical_to_pymunk_public_api(monkeypatch):
    """The hot loop calls chipmunk directly; pymunk's public API must give the very same frames
    (2,000 random commands in the training map, wall contacts and teleports included)."""
    world = load_map("training")
    rng = np.random.default_rng(5)
    cmds = rng.choice([-0.6, -0.3, 0.0, 0.3, 0.6], 2000)

    def run(fast):
        monkeypatch.setattr(Simulator, "fast_physics", fast)
        sim = Simulator(world, seed=3)
        frames = []
        for i, w in enumerate(cmds):
            f = sim.step(0.1524, float(w))
            frames.append((f.pose, f.ranges.copy(), f.bumper))
            if f.bumper and i % 5 == 0:
                sim.teleport(world.starts[i % len(world.starts)])
        return frames

    fast, public = run(True), run(False)
    assert sum(f[2] for f in fast) > 20  # the run does push into walls
    for a, b in zip(fast, public):
        assert a[0] == b[0] and a[2] == b[2] and np.array_equal(a[1], b[1])


def test_segment_clearance_matches_point_segment_distance():
    world = load_map("training")
    sim = Simulator(world)
    pts = np.random.default_rng(0).uniform(-1.0, 13.0, (500, 2))
    ref = point_segment_distance(pts, world.segments)
    got = np.array([sim.segments.distance_to(float(x), float(y)) for x, y in pts])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
