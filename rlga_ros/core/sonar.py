"""Ring of 16 ultrasound transducers (Nomad200 / Polaroid 6500-like), simulated with ray cones.

Why a cone of rays and an incidence limit: a real sonar reports the *nearest* echo anywhere in its
~25° beam, and a wall hit too obliquely reflects the pulse away (specular reflection) so no echo
returns. Those two effects - short readings at corners, max-range readings along grazing walls - are
what the state encoder must cope with; a single centre ray would make the simulation too kind.

Model per transducer ``i`` (pointing ``i * 360/n`` degrees CCW from the robot front, mounted on the
body circle): ``rays_per_cone`` rays spread evenly over the full field of view start at the
transducer; a ray *returns* if its nearest wall hit has incidence (angle to the wall normal) at most
``critical_incidence_deg``; the reading is the shortest returning hit distance [m], measured from
the transducer, else ``max_range``. Then Gaussian noise with
``sigma = sqrt(noise_sigma_m² + (noise_sigma_rel · reading)²)`` is added to echoes, with probability
``p_specular_miss`` a reading jumps to ``max_range``, and everything is clipped to
``[min_range, max_range]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .fields import ConfigError, param, validate
from .geometry import MISS, RayFan, SegmentSet
from .maps import Pose

__all__ = ["SonarConfig", "SonarRing"]


@dataclass(frozen=True)
class SonarConfig:
    """Sonar ring parameters (SI units; angles in degrees as the names say)."""

    n_transducers: int = param(16, "transducers in the ring", 1, 64)
    min_range: float = param(0.15, "shortest reading [m]", 0.0, 10.0)
    max_range: float = param(6.5, "longest reading [m]", 0.01, 50.0)
    field_of_view_deg: float = param(25.0, "cone width [deg]", 0.0, 179.0)
    rays_per_cone: int = param(5, "rays cast per transducer", 1, 100)
    mount_radius: float = param(0.24, "transducer distance from the centre [m]", 0.0, 2.0)
    noise_sigma_m: float = param(0.01, "absolute noise [m]", 0.0, 1.0)
    noise_sigma_rel: float = param(0.01, "relative noise", 0.0, 1.0)
    p_specular_miss: float = param(0.0, "probability of a missed echo", 0.0, 1.0)
    critical_incidence_deg: float = param(65.0, "no echo beyond this incidence [deg]", 0.0, 90.0, lo_open=True)
    incidence_soft_deg: float = param(10.0, "half-width of the soft specular band [deg]", 0.0, 45.0)

    def validate(self, where: str = "") -> "SonarConfig":
        """ConfigError (a ValueError) naming the first bad field (the fields' ranges, then the relations
        between them); returns ``self`` for chaining."""
        validate(self, where)
        if self.max_range <= self.min_range:
            raise ConfigError(f"{where}max_range: must be > min_range ({self.min_range}), got {self.max_range}")
        if self.rays_per_cone > 1 and self.field_of_view_deg == 0.0:
            raise ConfigError(f"{where}field_of_view_deg: must be > 0 when rays_per_cone > 1")
        return self


class SonarRing:
    """The transducer ring over one map's walls; :meth:`measure` gives the ``(n,)`` readings [m].

    All ``n * rays_per_cone`` rays are precomputed in the robot frame and cast in one vectorised
    call per measurement (float32 arithmetic: sub-millimetre, faster).
    """

    def __init__(self, segments: ArrayLike | SegmentSet, config: SonarConfig = SonarConfig()) -> None:
        self.config = config.validate()
        c = config
        if isinstance(segments, SegmentSet) and segments.dtype == np.float32:
            self.segments = segments
        else:
            seg = segments.segments if isinstance(segments, SegmentSet) else segments
            self.segments = SegmentSet(seg, dtype=np.float32)
        n, k = c.n_transducers, c.rays_per_cone
        #: ``(n,)`` transducer headings in the robot frame [rad], CCW from the front
        self.angles: np.ndarray = np.arange(n) * (2.0 * math.pi / n)
        half = math.radians(c.field_of_view_deg) / 2.0
        #: ``(k,)`` ray offsets inside a cone [rad]
        self.ray_offsets: np.ndarray = np.linspace(-half, half, k) if k > 1 else np.zeros(1)
        # ray j*n + i is ray j of transducer i: the per-transducer minimum is then over axis 0
        ray_angles = (self.ray_offsets[:, None] + self.angles[None, :]).ravel()
        mounts = c.mount_radius * np.stack([np.cos(self.angles), np.sin(self.angles)], axis=1)
        origins = np.tile(mounts, (k, 1))
        directions = np.stack([np.cos(ray_angles), np.sin(ray_angles)], axis=1)
        self.fan = RayFan(origins, directions, dtype=np.float32)
        self._n, self._k = n, k
        self._cos_crit = math.cos(math.radians(c.critical_incidence_deg)) - 1e-6
        # soft specular band: a ray returns with probability 1 below crit - soft, 0 above crit + soft,
        # linear in the incidence angle between (noiseless readings keep the hard threshold at crit)
        self._soft = c.incidence_soft_deg > 0.0
        self._inc_lo = math.radians(max(0.0, c.critical_incidence_deg - c.incidence_soft_deg))
        self._inc_width = math.radians(2.0 * c.incidence_soft_deg) if self._soft else 1.0
        self._max = float(c.max_range)
        self._min = float(c.min_range)

    @property
    def n(self) -> int:
        return self._n

    def measure(self, pose: Pose, rng: np.random.Generator | None = None) -> np.ndarray:
        """``(n,)`` float64 readings [m] at ``pose``; ``rng=None`` gives the noiseless readings."""
        return self.measure_xyt(pose.x, pose.y, pose.theta, rng)

    def measure_xyt(self, x: float, y: float, theta: float, rng: np.random.Generator | None = None) -> np.ndarray:
        """:meth:`measure` without building a :class:`Pose` (the simulator's hot path)."""
        c = self.config
        d, cos = self.segments.cast_fan_raw(self.fan, x, y, theta)
        # rays whose nearest hit is too oblique return no echo (a miss already has d >= MISS)
        if rng is not None and self._soft:
            inc = np.arccos(np.clip(cos, 0.0, 1.0))
            p_return = np.clip(1.0 - (inc - self._inc_lo) / self._inc_width, 0.0, 1.0)
            d = d + (rng.random(d.shape[0]) >= p_return) * np.float32(MISS)
        else:
            d = d + (cos < self._cos_crit) * np.float32(MISS)
        r = d.reshape(self._k, self._n).min(axis=0).astype(np.float64)
        echo = r <= self._max
        if rng is not None:
            sigma = np.sqrt(c.noise_sigma_m**2 + (c.noise_sigma_rel * np.minimum(r, self._max)) ** 2)
            r += sigma * rng.standard_normal(self._n)
            if c.p_specular_miss > 0.0:
                echo &= rng.random(self._n) >= c.p_specular_miss
        r[~echo] = self._max
        np.maximum(r, self._min, out=r)
        return np.minimum(r, self._max, out=r)
