"""The simulator: one robot state in a building -> one :class:`omnideep.frame.Frame`.

:class:`RigConfig` describes the robot's sensors (omni camera model and height, camera
effects, range camera, laser, sonar ring, odometry noise); :class:`Simulator` renders every
sensor and the ground truth at a pose; :func:`simulate_sequence` drives the robot along a
trajectory (:mod:`omnideep.sim.trajectory`) and yields frames.

Randomness (docs/CONVENTIONS.md): a sequence has one root ``SeedSequence`` (from an int seed
and the sequence number, or given); its trajectory, each odometry step ``k`` and each frame
``k``'s sensor noise draw from fixed children of it, so any frame can be regenerated alone
(the trajectory and the odometry chain replay without rendering).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from omnideep.config import config_from_dict, config_to_dict
from omnideep.frame import Frame
from omnideep.geometry.camera import CameraModel, camera_from_dict
from omnideep.sim.laser import LaserConfig, render_laser
from omnideep.sim.odometry import Odometry, OdometryConfig
from omnideep.sim.omnicam import (
    CameraEffects,
    OmniGeometry,
    Shader,
    default_omni_camera,
    omni_geometry,
    render_omni,
)
from omnideep.sim.rangecam import (
    RangeCameraConfig,
    Reflectivity,
    material_reflectivity,
    render_range_camera,
)
from omnideep.sim.scene import Scene
from omnideep.sim.sonar import SonarConfig, render_sonar
from omnideep.sim.trajectory import Trajectory, TrajectoryConfig, generate_trajectory

__all__ = [
    "RigConfig",
    "TrajectoryConfig",
    "SimWorld",
    "Simulator",
    "frame_rng",
    "sequence_seed",
    "sequence_trajectory",
    "sequence_odometry",
    "simulate_sequence",
]

#: Stream ids mixed into per-frame seeds.
_TRAJECTORY_STREAM, _ODOMETRY_STREAM, _RENDER_STREAM = 0, 1, 2


def _default_camera_dict() -> dict[str, Any]:
    return default_omni_camera().to_dict()


@dataclass(frozen=True)
class RigConfig:
    """The robot's sensor rig.

    Attributes:
        omni_camera: the omni camera model as a camera JSON dict
            (:func:`omnideep.geometry.camera.camera_from_dict`); default: 256x256, hyperbolic
            mirror ``xi = 0.85``, 75 deg vertical field of view from the blind spot around the
            robot's body to 12.5 deg above the horizon (:func:`omnideep.sim.omnicam.default_omni_camera`).
        camera_height: height of the mirror's viewpoint above the floor, metres.
        camera_effects: image formation of the omni camera.
        rangecam: the frontal range camera and its extrinsics (``preset: pmd | kinect``).
        laser: the 2D laser.
        sonar: the sonar ring.
        odometry: odometry noise.
    """

    omni_camera: dict[str, Any] = field(default_factory=_default_camera_dict)
    camera_height: float = 1.1
    camera_effects: CameraEffects = field(default_factory=CameraEffects)
    rangecam: RangeCameraConfig = field(default_factory=RangeCameraConfig.pmd)
    laser: LaserConfig = field(default_factory=LaserConfig)
    sonar: SonarConfig = field(default_factory=SonarConfig)
    odometry: OdometryConfig = field(default_factory=OdometryConfig)

    def __post_init__(self) -> None:
        if self.camera_height <= 0:
            raise ValueError(
                f"RigConfig.camera_height must be > 0 metres, got {self.camera_height}"
            )
        _ = self.camera  # validates the camera dict early

    @functools.cached_property
    def camera(self) -> CameraModel:
        """The omni camera model built from :attr:`omni_camera`."""
        return camera_from_dict(dict(self.omni_camera), source="rig.omni_camera")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "rig") -> RigConfig:
        """Build from a mapping (YAML); unknown keys raise a ``ValueError`` naming them."""
        return config_from_dict(cls, data, source=source)

    def to_dict(self) -> dict[str, Any]:
        """The rig as a JSON/YAML-ready dict (for dataset manifests)."""
        return config_to_dict(self)


class SimWorld(Protocol):
    """What the simulator needs from a world (``omnideep.sim.building.Building``)."""

    doors: np.ndarray

    def scene(self, nthreads: int = 0) -> Scene: ...

    def place_at(self, xy: np.ndarray) -> np.ndarray: ...


class Simulator:
    """Renders every sensor of a rig in one building.

    Args:
        building: the world (a ``Building``: ``scene()``, ``place_at``, ``doors``).
        rig: the sensor rig.
        shader: linear radiance of hits; default ``omnideep.sim.appearance.shade`` bound to
            ``building``.
        reflectivity: infrared reflectivity of hits for range-camera dropouts; default: the
            mean base albedo of each hit's material where the building has a material table
            (``Building.materials``), else the rig's constant.
        nthreads: ray-casting threads (0 = all cores; benchmarks use 1).
    """

    def __init__(
        self,
        building: Any,
        rig: RigConfig | None = None,
        *,
        shader: Shader | None = None,
        reflectivity: Reflectivity | None = None,
        nthreads: int = 0,
    ) -> None:
        self.building = building
        self.rig = rig or RigConfig()
        self.scene: Scene = building.scene(nthreads=nthreads)
        if shader is None:
            from omnideep.sim import appearance

            shader = functools.partial(appearance.shade, building)
        materials = getattr(building, "materials", None)
        if reflectivity is None and materials:
            reflectivity = material_reflectivity(np.array([m.base for m in materials], np.float32))
        self.shader = shader
        self.reflectivity = reflectivity
        self.geometry: OmniGeometry = omni_geometry(self.rig.camera, self.rig.camera_height)
        self.doors = np.asarray(building.doors, np.float32).reshape(-1, 7)

    def render(
        self,
        pose: np.ndarray,
        *,
        odometry: np.ndarray | None = None,
        time: float = 0.0,
        index: int = 0,
        sequence: int = 0,
        rng: np.random.Generator,
        timings: dict[str, float] | None = None,
    ) -> Frame:
        """Every sensor and the ground truth of a robot at ``pose``.

        Args:
            pose: ``(3,)`` world pose ``(x, y, yaw)``.
            odometry: ``(3,)`` odometry estimate to store (default: zeros).
            time: time stamp, seconds.
            index, sequence: the frame's position, stored in the frame.
            rng: the frame's generator (each sensor draws from its own spawned stream).
            timings: if given, the CPU milliseconds (``time.process_time``: waiting for a
                busy core does not count) of each stage are added to it.
        """
        pose = np.asarray(pose, np.float64)
        if pose.shape != (3,):
            raise ValueError(f"pose must have shape (3,) as (x, y, yaw), got {pose.shape}")
        omni_rng, range_rng, laser_rng, sonar_rng = rng.spawn(4)
        omni = render_omni(
            self.scene,
            self.shader,
            pose,
            self.geometry,
            self.rig.camera_effects,
            omni_rng,
            timings=timings,
        )
        t = _clock()
        depth = render_range_camera(
            self.scene, pose, self.rig.rangecam, range_rng, reflectivity=self.reflectivity
        )
        t = _tick(timings, "rangecam", t)
        laser = render_laser(self.scene, pose, self.rig.laser, laser_rng)
        sonar = render_sonar(self.scene, pose, self.rig.sonar, sonar_rng)
        t = _tick(timings, "laser_sonar", t)
        place = int(np.asarray(self.building.place_at(pose[None, :2]))[0])
        frame = Frame(
            omni_rgb=omni.rgb,
            rangecam_depth=depth,
            laser=laser,
            sonar=sonar,
            odometry=np.zeros(3) if odometry is None else np.asarray(odometry, np.float64).copy(),
            pose=pose.copy(),
            omni_range=omni.range,
            omni_semantic=omni.semantic,
            omni_layout=omni.layout,
            omni_instance=omni.instance,
            omni_valid=omni.valid,
            doors=self.doors.copy(),
            place=place,
            time=float(time),
            sequence=int(sequence),
            index=int(index),
        )
        _tick(timings, "frame", t)
        return frame


def _clock() -> float:
    return time.process_time()


def _tick(timings: dict[str, float] | None, key: str, t0: float) -> float:
    t1 = time.process_time()
    if timings is not None:
        timings[key] = timings.get(key, 0.0) + (t1 - t0) * 1e3
    return t1


def _child(root: np.random.SeedSequence, *keys: int) -> np.random.SeedSequence:
    """A fixed child of ``root`` (like ``root.spawn`` but stateless: the same keys, the same child)."""
    return np.random.SeedSequence(
        root.entropy, spawn_key=(*root.spawn_key, *keys), pool_size=root.pool_size
    )


def sequence_seed(seed: int | np.random.SeedSequence, sequence: int = 0) -> np.random.SeedSequence:
    """The root seed of a sequence: ``seed`` itself if a ``SeedSequence``, else ``(seed, sequence)``."""
    if isinstance(seed, np.random.SeedSequence):
        return seed
    return np.random.SeedSequence([int(seed), int(sequence)])


def sequence_trajectory(
    building: Any,
    trajectory_config: TrajectoryConfig,
    *,
    seed: int | np.random.SeedSequence,
    sequence: int = 0,
) -> Trajectory:
    """The trajectory of a sequence (deterministic in its seed)."""
    rng = np.random.default_rng(_child(sequence_seed(seed, sequence), _TRAJECTORY_STREAM))
    return generate_trajectory(building, trajectory_config, rng)


def sequence_odometry(
    trajectory: Trajectory,
    config: OdometryConfig,
    *,
    seed: int | np.random.SeedSequence,
    sequence: int = 0,
) -> np.ndarray:
    """The noisy odometry ``(K, 3)`` along a trajectory, in the odom frame (frame 0 at the origin).

    Step ``k`` draws from its own child seed, so the chain replays identically without rendering.
    """
    root = sequence_seed(seed, sequence)
    odometry = Odometry(config, trajectory.poses[0])
    out = np.zeros((len(trajectory), 3))
    for k in range(1, len(trajectory)):
        out[k] = odometry.update(
            trajectory.poses[k], np.random.default_rng(_child(root, _ODOMETRY_STREAM, k))
        )
    return out


def frame_rng(
    seed: int | np.random.SeedSequence, index: int, *, sequence: int = 0
) -> np.random.Generator:
    """The sensor-noise generator of frame ``index`` of a sequence."""
    return np.random.default_rng(_child(sequence_seed(seed, sequence), _RENDER_STREAM, index))


def simulate_sequence(
    building: Any,
    rig: RigConfig,
    trajectory_config: TrajectoryConfig,
    *,
    seed: int | np.random.SeedSequence,
    sequence: int = 0,
    simulator: Simulator | None = None,
    frame_seed: Callable[[int], np.random.SeedSequence] | None = None,
) -> Iterator[Frame]:
    """Drive the robot along a trajectory and yield one :class:`Frame` per pose.

    Args:
        building: the world.
        rig: the sensor rig.
        trajectory_config: how the robot moves.
        seed: the sequence's seed: an int (mixed with ``sequence``) or a ``SeedSequence``;
            the trajectory and the odometry chain derive from it.
        sequence: the sequence number (stored in the frames).
        simulator: a prepared simulator for ``building`` and ``rig`` (built if ``None``).
        frame_seed: the seed of frame ``k``'s sensor noise (default :func:`frame_rng`'s).

    Yields:
        Frames with odometry in the odom frame (the first pose is its origin).
    """
    trajectory = sequence_trajectory(building, trajectory_config, seed=seed, sequence=sequence)
    odometry = sequence_odometry(trajectory, rig.odometry, seed=seed, sequence=sequence)
    sim = simulator if simulator is not None else Simulator(building, rig)
    for k in range(len(trajectory)):
        rng = (
            np.random.default_rng(frame_seed(k))
            if frame_seed is not None
            else frame_rng(seed, k, sequence=sequence)
        )
        yield sim.render(
            trajectory.poses[k],
            odometry=odometry[k],
            time=float(trajectory.times[k]),
            index=k,
            sequence=sequence,
            rng=rng,
        )
