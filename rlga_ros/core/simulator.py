"""Lock-step 2-D simulator of a Nomad200-like robot: pymunk walls, a round body, bumper and sonar ring.

Why pymunk with a kinematic heading: the robot is a disc driven by commanded (v, w), not by forces,
but it must never pass through walls and should slide along them when pushed (as the real robot's
bumper ring does) instead of being stopped dead or spun. So each physics substep sets the body's
velocity to ``v · (cos θ, sin θ)`` and its angular velocity to ``w``; the disc has infinite moment,
zero friction and zero elasticity, and pymunk's contact solver removes only the velocity component
into the wall. Time advances only in :meth:`Simulator.step` - exactly one control period per call -
so learning runs as fast as the CPU allows and is deterministic from the seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

try:  # pymunk's cffi functions, called without the Python property/step wrappers (the hot loop)
    from pymunk._chipmunk import lib as _chipmunk
except ImportError:  # pragma: no cover - a pymunk without it falls back to the public API
    _chipmunk = None

from .fields import ConfigError, param, validate
from .geometry import SegmentSet
from .maps import Pose, WorldMap
from .sonar import SonarConfig, SonarRing

__all__ = ["RobotConfig", "SensorFrame", "Simulator"]

_ROBOT, _WALL = 1, 2
#: half thickness of the pymunk wall segments [m] (walls are thin lines in the map)
WALL_RADIUS = 0.005
#: pymunk's allowed overlap [m]; small, so the body stays within a millimetre of the true contact
COLLISION_SLOP = 0.001
#: overlap left after 1 s of pymunk's position correction (default ~0.002): corrects ~50% per substep
COLLISION_BIAS = 1e-6
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class RobotConfig:
    """Body and drive of the robot (paper: 15.24 cm/s, commands every 300 ms)."""

    radius: float = param(0.24, "robot body radius [m]", 0.05, 2.0)
    linear_speed: float = param(0.1524, "forward speed [m/s]", 0.01, 2.0)
    max_angular_speed: float = param(0.8, "largest |angular velocity| [rad/s]", 0.01, 10.0)
    control_period: float = param(
        0.3,
        "robot time per control step [s]: the one control period of every node and of the learning session",
        0.01,
        10.0,
    )
    substeps: int = param(6, "physics sub-steps per control period", 1, 100)

    def validate(self, where: str = "") -> "RobotConfig":
        """ConfigError (a ValueError) naming the first bad field (the fields' ranges, then the sub-step
        rule); returns ``self`` for chaining."""
        validate(self, where)
        # keep a substep's travel well below the body radius: pymunk must see every contact
        if self.linear_speed * self.control_period / self.substeps > 0.25 * self.radius:
            step = self.linear_speed * self.control_period / self.substeps
            raise ConfigError(
                f"{where}substeps: {self.substeps} is too few; each substep would move more than a "
                f"quarter of the radius ({step:.3f} m)"
            )
        return self


@dataclass(frozen=True)
class SensorFrame:
    """Everything sensed at the end of one control period (or after a reset/teleport)."""

    step: int
    time: float
    pose: Pose
    ranges: np.ndarray
    bumper: bool
    velocity: tuple[float, float]


class Simulator:
    """One robot in one :class:`WorldMap`; see the module docstring for the motion model.

    ``seed`` seeds the simulator's own sonar-noise generator (``None``: fresh OS entropy, not
    reproducible). Same seed + same command sequence -> identical frames.
    """

    #: step physics with direct chipmunk calls (False: pymunk's public API; same results, slower)
    fast_physics: bool = True

    def __init__(
        self,
        world: WorldMap,
        robot: RobotConfig = RobotConfig(),
        sonar: SonarConfig = SonarConfig(),
        seed: int | None = 0,
    ) -> None:
        self.world = world
        self.robot = robot.validate()
        self.sonar_config = sonar
        self.segments = SegmentSet(world.segments)
        self.sonar = SonarRing(world.segments, sonar)
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        self._dt = robot.control_period / robot.substeps
        self._steps = 0
        self._touched = False
        self._normals: list[tuple[float, float]] = []
        self._cmd = (0.0, 0.0)
        self._build_space()
        self._place(world.starts[0])

    # -- physics setup -------------------------------------------------------------------------
    def _build_space(self) -> None:
        """A fresh pymunk space (also on reset: no cached contacts leak between episodes)."""
        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.collision_slop = COLLISION_SLOP
        space.collision_bias = COLLISION_BIAS
        space.iterations = 10
        for x1, y1, x2, y2 in self.world.segments:
            s = pymunk.Segment(space.static_body, (float(x1), float(y1)), (float(x2), float(y2)), WALL_RADIUS)
            s.elasticity, s.friction, s.collision_type = 0.0, 0.0, _WALL
            space.add(s)
        body = pymunk.Body(1.0, math.inf)
        shape = pymunk.Circle(body, self.robot.radius)
        shape.elasticity, shape.friction, shape.collision_type = 0.0, 0.0, _ROBOT
        space.add(body, shape)
        space.on_collision(_ROBOT, _WALL, begin=self._on_contact, pre_solve=self._on_contact)
        self._space, self._body, self._shape = space, body, shape
        self._substep = self._fast_substep() if self.fast_physics else self._public_substep

    def _public_substep(self, vx: float, vy: float, dt: float) -> float:
        """One physics substep through pymunk's public API; returns the body angle after it."""
        self._body.velocity = (vx, vy)
        self._space.step(dt)
        return self._body.angle

    def _fast_substep(self):
        """:meth:`_public_substep` as direct chipmunk calls: ~1.6 µs less per substep (a third of the
        physics time). What ``Space.step`` adds around ``cpSpaceStep`` - deferred adds/removes and
        post-step callbacks - is never used here (this class only adds/removes outside a step), and a
        test checks both paths give bit-identical trajectories, so a pymunk change cannot slip by."""
        space = self._space
        cp_body, cp_space = getattr(self._body, "_body", None), getattr(space, "_space", None)
        if _chipmunk is None or cp_body is None or cp_space is None:  # pragma: no cover - other pymunk
            return self._public_substep
        set_velocity, step, get_angle = _chipmunk.cpBodySetVelocity, _chipmunk.cpSpaceStep, _chipmunk.cpBodyGetAngle

        def substep(vx: float, vy: float, dt: float) -> float:
            set_velocity(cp_body, (vx, vy))
            space._locked = True  # as Space.step does: collision callbacks see a locked space
            try:
                step(cp_space, dt)
            finally:
                space._locked = False
            return get_angle(cp_body)

        return substep

    def _on_contact(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        self._touched = True
        n = arbiter.normal  # from the robot (shape a) towards the wall
        self._normals.append((n.x, n.y))

    def _place(self, pose: Pose) -> None:
        for v in (pose.x, pose.y, pose.theta):
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"pose: coordinates must be finite numbers, got {pose!r}")
        clearance = self.segments.distance_to(pose.x, pose.y)
        if clearance < self.robot.radius - 0.01:
            raise ValueError(
                f"pose {pose!r} puts the robot inside a wall of map {self.world.name!r}: centre "
                f"{clearance:.3f} m from a wall, radius {self.robot.radius} m"
            )
        b = self._body
        self._space.remove(b, self._shape)  # drops cached contacts (no stale impulses after a jump)
        b.position = (float(pose.x), float(pose.y))
        b.angle = math.remainder(float(pose.theta), _TWO_PI)
        b.velocity = (0.0, 0.0)
        b.angular_velocity = 0.0
        self._space.add(b, self._shape)
        self._touched = False
        self._normals.clear()
        self._cmd = (0.0, 0.0)

    # -- public API ----------------------------------------------------------------------------
    @property
    def pose(self) -> Pose:
        x, y = self._body.position
        return Pose(x, y, math.remainder(self._body.angle, _TWO_PI))

    @property
    def time(self) -> float:
        """Simulated time [s]: control periods stepped since the last reset."""
        return self._steps * self.robot.control_period

    @property
    def step_count(self) -> int:
        return self._steps

    @property
    def noise_rng(self) -> np.random.Generator:
        """The sonar-noise generator (checkpoints digest its state)."""
        return self._rng

    def reset(self, pose: Pose | None = None, seed: int | None = None) -> SensorFrame:
        """Fresh physics at ``pose`` (default ``world.starts[0]``), time and step back to 0.

        ``seed`` (optional) re-seeds the noise generator; otherwise its stream simply continues.
        """
        if seed is not None:
            self._seed = seed
            self._rng = np.random.default_rng(seed)
        self._build_space()
        self._place(self.world.starts[0] if pose is None else pose)
        self._steps = 0
        return self.sense()

    def set_world(self, world: WorldMap) -> None:
        """Swap the walls (several learning maps, :mod:`.learning_maps`): a fresh space in ``world``; the noise
        generator, time and step count go on. The robot must be placed next (:meth:`teleport`)."""
        self.world = world
        self.segments = SegmentSet(world.segments)
        self.sonar = SonarRing(world.segments, self.sonar_config)
        self._build_space()

    def teleport(self, pose: Pose) -> SensorFrame:
        """Move the robot to ``pose`` at rest with the bumper cleared; time and step keep counting."""
        self._place(pose)
        return self.sense()

    def sense(self) -> SensorFrame:
        """The frame at the current pose without advancing time (draws fresh sonar noise)."""
        b = self._body
        x, y = b.position
        th = math.remainder(b.angle, _TWO_PI)
        ranges = self.sonar.measure_xyt(x, y, th, self._rng)
        return SensorFrame(
            self._steps, self._steps * self.robot.control_period, Pose(x, y, th), ranges, self._touched, self._cmd
        )

    def step(self, v: float, w: float) -> SensorFrame:
        """Drive with linear ``v`` [m/s] and angular ``w`` [rad/s] for one control period.

        ``v`` is clipped to ``±linear_speed`` and ``w`` to ``±max_angular_speed``; NaN/inf raise
        ``ValueError``. The frame's bumper is True if the body touched a wall during the period.
        """
        v, w = float(v), float(w)
        if not (math.isfinite(v) and math.isfinite(w)):
            raise ValueError(f"step: commands must be finite, got v={v!r}, w={w!r}")
        rc = self.robot
        v = min(max(v, -rc.linear_speed), rc.linear_speed)
        w = min(max(w, -rc.max_angular_speed), rc.max_angular_speed)
        b, substep, dt = self._body, self._substep, self._dt
        self._touched = False
        b.angular_velocity = w
        th = b.angle
        cos, sin = math.cos, math.sin
        normals = self._normals
        for _ in range(rc.substeps):
            vx, vy = v * cos(th), v * sin(th)
            # slide: drop the commanded component into walls touched in the last substep, because
            # pymunk moves the body with this velocity *before* it solves the contact
            for nx, ny in normals:
                into = vx * nx + vy * ny
                if into > 0.0:
                    vx, vy = vx - into * nx, vy - into * ny
            normals.clear()
            th = substep(vx, vy, dt)
        if abs(th) > 2.0 * _TWO_PI:  # keep the integrated angle small (float precision over long runs)
            b.angle = math.remainder(th, _TWO_PI)
        self._steps += 1
        self._cmd = (v, w)
        return self.sense()
