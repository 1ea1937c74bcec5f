"""Sonar ring: geometry of the cone, range limits, specular cut-off, noise statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rlga_ros.core.geometry import point_segment_distance, ray_segment_intersections
from rlga_ros.core.maps import Pose
from rlga_ros.core.sonar import SonarConfig, SonarRing


def box(half: float) -> np.ndarray:
    h = half
    return np.array([[-h, -h, h, -h], [h, -h, h, h], [h, h, -h, h], [-h, h, -h, -h]], dtype=float)


ROOM = box(2.0)
QUIET = SonarConfig(noise_sigma_m=0.0, noise_sigma_rel=0.0, p_specular_miss=0.0)


def test_geometry_matches_brute_force():
    rng = np.random.default_rng(0)
    seg = rng.uniform(0, 10, (60, 4))
    o = rng.uniform(3, 7, (80, 2))
    a = rng.uniform(-math.pi, math.pi, 80)
    d = np.stack([np.cos(a), np.sin(a)], axis=1)
    dist, idx, cos = ray_segment_intersections(o, d, seg)
    for i in range(80):
        best, bj = np.inf, -1
        for j, (x1, y1, x2, y2) in enumerate(seg):
            dx, dy = x2 - x1, y2 - y1
            den = d[i, 0] * dy - d[i, 1] * dx
            if den == 0:
                continue
            qx, qy = x1 - o[i, 0], y1 - o[i, 1]
            s, t = (qx * dy - qy * dx) / den, (qx * d[i, 1] - qy * d[i, 0]) / den
            if s >= 0 and 0 <= t <= 1 and s < best:
                best, bj = s, j
        assert dist[i] == pytest.approx(best, abs=1e-9) if np.isfinite(best) else np.isinf(dist[i])
        assert idx[i] == bj
        if bj >= 0:
            n = np.array([-(seg[bj, 3] - seg[bj, 1]), seg[bj, 2] - seg[bj, 0]])
            assert cos[i] == pytest.approx(abs(d[i] @ n) / np.linalg.norm(n), abs=1e-9)
    # rays that hit nothing
    dist, idx, cos = ray_segment_intersections([[20.0, 20.0]], [[1.0, 0.0]], seg)
    assert np.isinf(dist[0]) and idx[0] == -1 and cos[0] == 0.0
    assert point_segment_distance([[0.0, 0.5], [3.0, 3.0]], ROOM) == pytest.approx([1.5, math.hypot(1, 1)])


def test_normal_incidence_square_room():
    ring = SonarRing(ROOM, QUIET)
    r = ring.measure(Pose(0.0, 0.0, 0.0), None)
    assert r.shape == (16,) and r.dtype == np.float64
    for i in (0, 4, 8, 12):
        assert r[i] == pytest.approx(2.0 - 0.24, abs=0.01)
    # off-centre: left wall nearer, right wall farther (sonar 4 = left, 12 = right)
    r = ring.measure(Pose(0.0, 1.0, 0.0), None)
    assert r[4] == pytest.approx(0.76, abs=0.01) and r[12] == pytest.approx(2.76, abs=0.01)
    # rotating the robot rotates the readings
    r90 = ring.measure(Pose(0.0, 1.0, math.pi / 2), None)
    assert r90[0] == pytest.approx(0.76, abs=0.01) and r90[8] == pytest.approx(2.76, abs=0.01)


def test_diagonal_reads_nearest_ray_of_cone():
    ring = SonarRing(ROOM, QUIET)
    r = ring.measure(Pose(0.0, 0.0, 0.0), None)
    m = 0.24 * math.cos(math.pi / 4)
    half = math.radians(12.5)
    # edge rays of the 45° cone reach the walls first: (2 - m) / sin(45° + 12.5°)
    expected = (2.0 - m) / math.sin(math.pi / 4 + half)
    for i in (2, 6, 10, 14):
        assert r[i] == pytest.approx(expected, abs=0.005)
    assert expected < (2.0 - m) / math.sin(math.pi / 4) - 0.3  # the cone matters


def test_out_of_range_gives_max_range():
    ring = SonarRing(box(10.0), QUIET)
    r = ring.measure(Pose(0.0, 0.0, 0.3), None)
    assert np.all(r == QUIET.max_range)


def test_min_range_clip():
    ring = SonarRing(ROOM, QUIET)
    r = ring.measure(Pose(2.0 - 0.3, 0.0, 0.0), None)  # transducer 6 cm from the wall
    assert r[0] == pytest.approx(QUIET.min_range)


def test_critical_incidence_no_echo():
    wall = np.array([[-50.0, 1.0, 50.0, 1.0]])
    ring = SonarRing(wall, QUIET)
    pose = Pose(0.0, 0.0, 0.0)
    r = ring.measure(pose, None)
    # front cone hits the wall only at >= 77.5° incidence: no echo
    assert r[0] == QUIET.max_range
    assert r[4] == pytest.approx(0.76, abs=0.01)
    lax = SonarRing(
        wall, SonarConfig(noise_sigma_m=0, noise_sigma_rel=0, p_specular_miss=0, critical_incidence_deg=80.0)
    )
    assert lax.measure(pose, None)[0] == pytest.approx((1.0) / math.sin(math.radians(12.5)), abs=0.01)


def test_noise_sigma():
    cfg = SonarConfig(p_specular_miss=0.0)
    ring = SonarRing(ROOM, cfg)
    rng = np.random.default_rng(5)
    x = np.array([ring.measure(Pose(0.0, 0.0, 0.0), rng)[0] for _ in range(3000)])
    sigma = math.hypot(cfg.noise_sigma_m, cfg.noise_sigma_rel * 1.76)
    assert x.std() == pytest.approx(sigma, rel=0.1)
    assert abs(x.mean() - 1.76) < 4 * sigma / math.sqrt(len(x))


def test_specular_miss_rate():
    cfg = SonarConfig(p_specular_miss=0.2, noise_sigma_m=0.0, noise_sigma_rel=0.0)
    ring = SonarRing(ROOM, cfg)
    rng = np.random.default_rng(6)
    x = np.array([ring.measure(Pose(0.0, 0.0, 0.0), rng) for _ in range(1000)])
    rate = float(np.mean(x == cfg.max_range))
    assert rate == pytest.approx(0.2, abs=0.02)


def test_seeded_noise_reproducible():
    ring = SonarRing(ROOM)
    a = ring.measure(Pose(0.1, 0.2, 0.3), np.random.default_rng(1))
    b = ring.measure(Pose(0.1, 0.2, 0.3), np.random.default_rng(1))
    assert np.array_equal(a, b)


@pytest.mark.parametrize(
    "field,value",
    [
        ("n_transducers", 0),
        ("max_range", 0.1),
        ("p_specular_miss", 1.5),
        ("critical_incidence_deg", 0.0),
        ("noise_sigma_m", -1.0),
        ("rays_per_cone", 2.5),
        ("field_of_view_deg", float("nan")),
    ],
)
def test_config_validate_names_field(field, value):
    with pytest.raises(ValueError, match=field):
        SonarConfig(**{field: value}).validate()


@pytest.mark.parametrize("incidence,expected", [(45.0, 1.0), (60.0, 0.75), (65.0, 0.5), (70.0, 0.25), (80.0, 0.0)])
def test_specular_misses_depend_on_incidence(incidence, expected):
    """Soft specular band (Kuc & Siegel 1987; Leonard & Durrant-Whyte 1992): a smooth wall returns the
    pulse when hit near its normal and reflects it away when grazed; between crit ± soft the probability
    of an echo falls linearly with the incidence angle. No incidence-independent misses by default."""
    cfg = SonarConfig(noise_sigma_m=0.0, noise_sigma_rel=0.0, rays_per_cone=1, field_of_view_deg=0.0)
    assert cfg.p_specular_miss == 0.0 and cfg.critical_incidence_deg == 65.0 and cfg.incidence_soft_deg == 10.0
    # transducer 0 looks along +x; a long wall through (2, 0) whose normal is `incidence` away from -x
    a = math.radians(incidence)
    tx, ty = math.sin(a), math.cos(a)  # wall direction
    wall = np.array([[2.0 - 50 * tx, -50 * ty, 2.0 + 50 * tx, 50 * ty]])
    ring = SonarRing(wall, cfg)
    rng = np.random.default_rng(3)
    echo = np.mean([ring.measure(Pose(0.0, 0.0, 0.0), rng)[0] < cfg.max_range for _ in range(2000)])
    assert echo == pytest.approx(expected, abs=0.04)
    # noiseless readings keep the hard cut-off at the critical angle
    assert (ring.measure(Pose(0.0, 0.0, 0.0), None)[0] < cfg.max_range) == (incidence <= 65.0)
