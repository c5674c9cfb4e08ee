"""The main job: a mission in an unseen building, mapping as it goes, then global localisation.

Each frame of the loop, in named steps:

1. **sense**: the simulator renders every sensor at the robot's true pose (the noisy
   odometry estimate rides along in the frame);
2. **perceive**: the perception (the ONNX model, or ground truth for testing) turns the
   frame into a :class:`~omnideep.navigation.perception.Percept`: bird's-eye free space,
   place probabilities, per-azimuth doors; the percept carries the rig's laser geometry,
   so that the arbiter marks the scan's hits as obstacles (``ArbiterConfig.laser_safety``);
3. **decide**: the mission's :class:`~omnideep.navigation.arbitration.Arbiter` (obstacle
   avoidance always on, the safety supervisor first) gives a unicycle command;
4. **act**: the robot moves by the command unless the move would touch something (a
   collision is counted and the robot stays);
5. **map**: the free space updates the log-odds occupancy grid through the inverse sensor
   model, the laser updates a laser-only grid of the same run (for comparison), and the
   place probabilities update the semantic map; everything goes to the MCAP log.

Mapping uses the robot's true pose (the thesis builds its maps with known poses, 8.3);
localisation then runs on that map from a new, unknown start, with the noisy odometry only.
``loop_hz`` counts steps 2, 3 and 5 (what the robot's CPU runs per frame), not rendering.
World faults (:mod:`omnideep.runtime.faults`: a person stepping in front, a door closing)
change the scene before step 1 of their frame and join the collision check of step 4.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from omnideep.classes import PLACE
from omnideep.frame import Frame
from omnideep.mapping.inverse_sensor import (
    InverseSensorConfig,
    inverse_sensor_birdseye,
    inverse_sensor_laser,
)
from omnideep.mapping.occupancy import GridSpec, OccupancyGrid
from omnideep.mapping.semantic_map import SemanticMap
from omnideep.navigation.avoidance import with_laser_obstacles
from omnideep.navigation.perception import Percept
from omnideep.sim.laser import laser_azimuths
from omnideep.sim.odometry import Odometry
from omnideep.sim.robot import PIONEER_RADIUS, unicycle_step, wrap_angle

__all__ = [
    "Perception",
    "World",
    "MissionOutcome",
    "LocalisationOutcome",
    "start_pose",
    "run_mission",
    "localise",
    "local_occupancy",
    "map_spec",
    "start_pose_random",
]


class Perception(Protocol):
    """What the loop needs of a perception: ``percept(frame) -> Percept`` (``free`` NaN where
    unknown); :class:`omnideep.runtime.perception.OnnxPerception` and
    :class:`omnideep.navigation.ground_truth.GroundTruthPerception` are two."""

    def percept(self, frame: Frame) -> Percept: ...


@dataclass
class World:
    """The simulated robot in its building.

    Attributes:
        building: the ``Building``.
        sim: its :class:`omnideep.sim.simulator.Simulator`.
        rng: every random draw of the run (frames, odometry).
        radius: the robot's footprint radius, metres.
    """

    building: Any
    sim: Any
    rng: np.random.Generator
    radius: float = PIONEER_RADIUS
    faults: Any = None  # omnideep.runtime.faults.WorldFaults: objects added during the run

    def render(self, pose: np.ndarray, odometry: np.ndarray, t: float, index: int) -> Frame:
        return self.sim.render(pose, odometry=odometry, time=t, index=index, rng=self.rng.spawn(1)[0])

    def move(self, pose: np.ndarray, v: float, w: float, dt: float) -> tuple[np.ndarray, bool]:
        """The pose after ``dt`` at ``(v, w)``, and whether that move collided (then the
        robot only turns on the spot, as its bumpers would stop it)."""
        new = unicycle_step(pose, v, w, dt)
        if bool(self.building.is_free(new[None, :2], self.radius)[0]) and (
            self.faults is None or self.faults.is_free(new[:2], self.radius)
        ):
            return new, False
        turned = unicycle_step(pose, 0.0, w, dt)
        return turned, abs(v) > 1e-6


def start_pose(building: Any, rng: np.random.Generator, place: str = "corridor") -> np.ndarray:
    """A pose at one end of the building's longest run of ``place`` waypoints, facing along
    the corridor it stands in.

    The run's ends are its waypoints farthest along the principal axis of all its
    waypoints; the robot starts at one of them (chosen by ``rng``). It faces along the long
    side of the plan rectangle it stands in, towards that rectangle's centre: with a
    branching (T or L shaped) run the principal axis is diagonal, and facing along it
    pointed the robot at a doorway beside the corridor's end (tuning building 20085).
    Without a plan rectangle of the ``place`` there, it faces along the principal axis.
    """
    wp = np.asarray(building.waypoints, np.float64)
    kind = PLACE.index(place)
    pts = wp[wp[:, 2] == kind, :2]
    if len(pts) < 2:
        pts = wp[:, :2]
    centre = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - centre, full_matrices=False)
    axis = vt[0]
    along = (pts - centre) @ axis
    sign = 1.0 if rng.random() < 0.5 else -1.0
    k = int(np.argmin(sign * along))
    heading = math.atan2(sign * axis[1], sign * axis[0])
    region = int(building.region_at(pts[k][None])[0])
    if region >= 0 and building.plan.regions[region].kind == kind:
        r = building.plan.regions[region]
        to_centre = np.array([(r.x0 + r.x1) / 2, (r.y0 + r.y1) / 2]) - pts[k]
        if r.width >= r.height:
            heading = 0.0 if to_centre[0] >= 0 else math.pi
        else:
            heading = math.pi / 2 if to_centre[1] >= 0 else -math.pi / 2
    return np.array([pts[k, 0], pts[k, 1], heading])


def local_occupancy(percept: Percept, config: InverseSensorConfig | None = None) -> np.ndarray | None:
    """The inverse sensor model's local grid of a percept's bird's-eye free space (None for
    a dropped frame)."""
    if percept.free is None:
        return None
    free = np.asarray(percept.free, np.float32)
    valid = np.isfinite(free)
    return inverse_sensor_birdseye(
        np.nan_to_num(free, nan=0.0), percept.resolution, valid=valid, config=config or InverseSensorConfig()
    )


@dataclass
class MissionOutcome:
    """What the mission did (see :func:`run_mission`)."""

    behaviors: list[dict[str, Any]] = field(default_factory=list)
    steps: int = 0
    collisions: int = 0
    contact_frames: int = 0
    distance_m: float = 0.0
    trajectory: list[np.ndarray] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)
    step_ms: list[float] = field(default_factory=list)
    stage_ms: dict[str, list[float]] = field(default_factory=lambda: {"perception": [], "behaviors": [], "mapping": []})


def run_mission(
    world: World,
    perception: Perception,
    arbiter: Any,
    *,
    start: np.ndarray,
    occupancy: OccupancyGrid,
    laser_map: OccupancyGrid,
    semantic: SemanticMap,
    rig: Any,
    rate_hz: float,
    max_steps: int,
    local_size: tuple[int, int] = (120, 120),
    log: Any = None,
    image_every: int = 5,
    faults: dict[str, Any] | None = None,
    bumper_frames: int = 10,
    inverse_sensor: InverseSensorConfig | None = None,
    progress: Callable[[int, str], None] | None = None,
) -> MissionOutcome:
    """Drive the mission frame by frame until it finishes or ``max_steps`` frames pass.

    A collision is one contact: the frames from the robot touching something until it is
    clear again count once (``contact_frames`` counts them all). A robot held in contact for
    ``bumper_frames`` frames in a row is stuck: the mission stops there (its remaining
    behaviors fail) rather than push on.

    Args:
        world: the simulated robot.
        perception: frames to percepts.
        arbiter: the mission (:func:`omnideep.navigation.missions.navigator`).
        start: ``(3,)`` true start pose, world frame.
        occupancy, laser_map, semantic: the maps to update (world frame).
        inverse_sensor: the vision inverse sensor model of the occupancy map's updates
            (None: the default, the whole view).
        rig: the sensor rig (laser geometry for the laser map).
        rate_hz: frames per second of the robot's clock.
        max_steps: frames at most.
        local_size: ``(rows, cols)`` of the local grids (the laser's as the perception's).
        log: an :class:`omnideep.mapping.mcap_log.McapLog` or None.
        image_every: log every n-th omni image.
        faults: the :class:`omnideep.runtime.faults.FaultConfig` fields as a mapping:
            ``drop_frames`` (frame indices without a camera image), ``odometry_spike`` (a
            frame index whose odometry jumps by 1 m), ``person_at_frame`` (a person steps
            in front of the robot), ``close_door_at_frame`` (the nearest open door ahead
            closes); each is reported in ``events``.
        progress: called with ``(step, status line)`` each frame.
    """
    from omnideep.runtime.faults import FaultConfig, WorldFaults

    fault_config = FaultConfig.from_dict(dict(faults or {}))
    dropped = set(fault_config.drop_frames)
    spike_at = fault_config.odometry_spike
    if fault_config.person_at_frame is not None or fault_config.close_door_at_frame is not None:
        world.faults = WorldFaults(fault_config, world.building, world.sim)
    dt = 1.0 / rate_hz
    pose = np.asarray(start, np.float64).copy()
    odometry = Odometry(rig.odometry, pose)
    odo = np.zeros(3)
    spike = np.zeros(3)
    out = MissionOutcome()
    azimuths = laser_azimuths(rig.laser)
    last_results = 0
    contact = 0
    for step in range(max_steps):
        t = step * dt
        if spike_at is not None and step == int(spike_at):
            spike = spike + np.array([1.0, 0.0, 0.0])
            out.events.append({"step": step, "fault": "odometry_spike", "jump_m": 1.0})
        if world.faults is not None:
            for event in world.faults.step(step, pose):
                out.events.append(event)
                if log is not None:
                    log.log(t, f"fault: {event}", level="warning")
        frame = world.render(pose, odo + spike, t, step)
        t0 = time.perf_counter()
        percept = _with_range_sensors(perception.percept(frame), frame, rig)
        if step in dropped:
            percept = Percept(time=percept.time, odometry=percept.odometry, resolution=percept.resolution)
            out.events.append({"step": step, "fault": "dropped_frame"})
        t1 = time.perf_counter()
        command, report = arbiter.step(percept, now=t)
        t2 = time.perf_counter()
        local = local_occupancy(percept, inverse_sensor)
        if local is not None:
            occupancy.update(local, pose, percept.resolution)
        if percept.place is not None:
            semantic.update(pose, percept.place, occupancy.free_mask())
        t3 = time.perf_counter()
        laser_map.update(
            inverse_sensor_laser(
                frame.laser, azimuths, size=local_size, resolution=percept.resolution,
                max_range=rig.laser.max_range, mount_x=rig.laser.mount_x,
            ),
            pose,
            percept.resolution,
        )
        out.stage_ms["perception"].append((t1 - t0) * 1e3)
        out.stage_ms["behaviors"].append((t2 - t1) * 1e3)
        out.stage_ms["mapping"].append((t3 - t2) * 1e3)
        out.step_ms.append((t3 - t0) * 1e3)
        if report.status in ("stopped",) and (not out.events or out.events[-1].get("message") != report.message):
            out.events.append({"step": step, "status": report.status, "message": report.message})
        if log is not None:
            if step % image_every == 0:
                log.image(t, frame.omni_rgb)
            log.pose(t, pose)
            log.odometry(t, odo + spike)
            log.command(t, command.v, command.w, behavior=report.name)
            if report.status not in ("running",):
                log.log(t, f"{report.status}: {report.message}")
        new_pose, hit = world.move(pose, command.v, command.w, dt)
        if hit:
            out.contact_frames += 1
            contact += 1
            if contact == 1:
                out.collisions += 1
                out.events.append({"step": step, "collision": True, "pose": pose.round(3).tolist()})
        else:
            contact = 0
        out.distance_m += float(np.hypot(*(new_pose[:2] - pose[:2])))
        pose = new_pose
        odo = odometry.update(pose, world.rng)
        out.trajectory.append(pose.copy())
        out.steps = step + 1
        for result in arbiter.results[last_results:]:
            true_place = PLACE[int(world.building.place_at(pose[None, :2])[0])] if _inside(world, pose) else None
            behavior = arbiter.mission[len(out.behaviors)]
            ok = result.status == "succeeded" and (behavior.end is None or true_place in behavior.end)
            out.behaviors.append(
                {
                    "name": result.name,
                    "status": result.status,
                    "message": result.message,
                    "end_place_commanded": list(behavior.end) if behavior.end else None,
                    "end_place_recognised": result.end_place,
                    "end_place_true": true_place,
                    "success": bool(ok),
                    "retried": list(result.retried),
                    "frames": int(result.frames),
                    "step": step,
                }
            )
        last_results = len(arbiter.results)
        if progress is not None:
            progress(step, f"{report.name or 'done'} · {report.stage} · {report.status}")
        if arbiter.finished:
            break
        if contact >= bumper_frames:
            out.events.append({"step": step, "status": "stuck",
                               "message": f"held against an obstacle for {contact} frames: mission stopped"})
            if log is not None:
                log.log(t, f"stuck against an obstacle for {contact} frames: mission stopped", level="error")
            break
    # Behaviors never reached (time out of the mission) count as failures.
    for behavior in arbiter.mission[len(out.behaviors) :]:
        out.behaviors.append(
            {"name": behavior.name, "status": "not_reached", "message": f"mission stopped after {out.steps} frames",
             "end_place_commanded": list(behavior.end) if behavior.end else None, "end_place_recognised": None,
             "end_place_true": None, "success": False, "retried": [], "frames": 0, "step": out.steps}
        )
    return out


def _with_range_sensors(percept: Percept, frame: Frame, rig: Any) -> Percept:
    """The percept with the rig's laser geometry, so that obstacle avoidance can use the scan,
    and the frame's sonar ring, for the footprint guard (:mod:`omnideep.navigation.footprint`)."""
    if percept.laser is not None:
        percept = dataclasses.replace(
            percept, laser_azimuth=laser_azimuths(rig.laser), laser_mount_x=float(rig.laser.mount_x),
            laser_max_range=float(rig.laser.max_range),
        )
    if frame.sonar is None:
        return percept
    return dataclasses.replace(
        percept, sonar=np.asarray(frame.sonar, np.float64), sonar_max_range=float(rig.sonar.max_range)
    )


def _inside(world: World, pose: np.ndarray) -> bool:
    place = int(world.building.place_at(pose[None, :2])[0])
    return 0 <= place < len(PLACE)


@dataclass
class LocalisationOutcome:
    """Global localisation on the built map from an unknown start (see :func:`localise`)."""

    converged_after_m: float | None = None
    rmse_m: float | None = None
    errors_m: list[float] = field(default_factory=list)
    yaw_errors_rad: list[float] = field(default_factory=list)
    travelled_m: list[float] = field(default_factory=list)
    truth: list[np.ndarray] = field(default_factory=list)
    estimates: list[np.ndarray] = field(default_factory=list)
    update_ms: list[float] = field(default_factory=list)
    kidnapped: dict[str, Any] | None = None


def localise(
    world: World,
    perception: Perception,
    localizer: Any,
    avoidance: Any,
    *,
    start: np.ndarray,
    rig: Any,
    rate_hz: float,
    steps: int,
    speed: float,
    converged_within: float,
    converged_frames: int,
    converged_yaw_within: float = np.pi,
    kidnap_at: int | None = None,
    mapped: Callable[[np.ndarray], np.ndarray] | None = None,
    drive: Any = None,
    kidnap_min_distance: float = 2.0,
    inverse_sensor: InverseSensorConfig | None = None,
    progress: Callable[[int, str], None] | None = None,
) -> LocalisationOutcome:
    """Drive from ``start``, localising globally on the map.

    The drive is ``drive`` (a :class:`omnideep.runtime.path_drive.RouteReplay` already
    started at ``start``: the mission's route replayed) or, without one, a wander: straight
    on at ``speed`` with ``avoidance`` when something is ahead.

    The localizer (:class:`omnideep.mapping.mcl.MonteCarloLocalizer`) starts from particles
    uniform over the map's free cells and sees only odometry and the perception's local
    grids. The run has converged after the first frame from which the estimate stays within
    ``converged_within`` metres and ``converged_yaw_within`` radians of the truth for
    ``converged_frames`` frames (a heading turned half round, as in a corridor that looks the
    same both ways, is not converged, wherever the position); the RMSE is
    over the frames after that. With ``kidnap_at``, the robot is carried to a random free
    pose at that frame, at least ``kidnap_min_distance`` metres away (odometry unaware; a
    frame of the replayed route, or a waypoint ``mapped`` accepts: somewhere the map knows),
    and the frames it takes to re-converge are kept. ``inverse_sensor`` makes the local grids
    matched against the map (None: the default model, the whole view).
    """
    from omnideep.navigation.command import STOP, Command

    dt = 1.0 / rate_hz
    pose = np.asarray(start, np.float64).copy()
    odometry = Odometry(rig.odometry, pose)
    odo_prev = odo_curr = np.zeros(3)
    travelled = 0.0
    out = LocalisationOutcome()
    localizer.init_global()
    avoidance.reset()
    kidnap_step = None
    for step in range(steps):
        if kidnap_at is not None and step == kidnap_at:
            # carried away (at least kidnap_min_distance, the farthest of a few draws
            # otherwise): the true pose jumps, the odometry does not notice
            pose = _kidnap_pose(world, pose, mapped, drive, kidnap_min_distance, remaining=steps - step)
            estimate_before = odometry.estimate.copy()
            odometry = Odometry(rig.odometry, pose)
            odometry.estimate = estimate_before
            kidnap_step = step
        frame = world.render(pose, odo_curr, step * dt, step)
        percept = perception.percept(frame)
        t0 = time.perf_counter()
        estimate = localizer.update(
            odo_prev, odo_curr, local_occupancy(percept, inverse_sensor), percept.resolution
        )
        out.update_ms.append((time.perf_counter() - t0) * 1e3)
        err = float(np.hypot(*(estimate.pose[:2] - pose[:2])))
        out.errors_m.append(err)
        out.yaw_errors_rad.append(abs(float(wrap_angle(estimate.pose[2] - pose[2]))))
        out.travelled_m.append(travelled)
        out.truth.append(pose.copy())
        out.estimates.append(np.asarray(estimate.pose, np.float64).copy())
        if drive is not None:
            new_pose = drive.advance()  # the recorded route: the next pose of the mission
        else:
            # a wander: straight on, obstacle avoidance when something is ahead; stop when blind
            if percept.free is None:
                command = STOP
            else:
                free = with_laser_obstacles(
                    percept.free, percept.resolution, frame.laser, laser_azimuths(rig.laser),
                    mount_x=rig.laser.mount_x, max_range=rig.laser.max_range,
                )
                command = avoidance.step(free, percept.resolution) or Command(speed, 0.0)
            new_pose, _ = world.move(pose, command.v, command.w, dt)
        travelled += float(np.hypot(*(new_pose[:2] - pose[:2])))
        pose = new_pose
        odo_prev, odo_curr = odo_curr, odometry.update(pose, world.rng)
        if progress is not None:
            progress(step, f"localising · error {err:.2f} m")
    errors = np.asarray(out.errors_m)
    ok = (errors <= converged_within) & (np.asarray(out.yaw_errors_rad) <= converged_yaw_within)
    first = _first_converged(ok, converged_frames)
    if first is not None:
        out.converged_after_m = float(out.travelled_m[first])
        after = errors[first:] if kidnap_step is None else errors[first:kidnap_step]
        out.rmse_m = float(np.sqrt(np.mean(after**2))) if len(after) else None
    if kidnap_step is not None:
        again = _first_converged(ok[kidnap_step:], converged_frames)
        out.kidnapped = {"step": kidnap_step, "recovered": again is not None,
                         "recovered_after_frames": again}
    return out


def _kidnap_pose(
    world: World, pose: np.ndarray, mapped: Callable[[np.ndarray], np.ndarray] | None, drive: Any,
    min_distance: float, tries: int = 20, remaining: int | None = None,
) -> np.ndarray:
    """Where the kidnapper drops the robot: the first of ``tries`` random starts (frames of
    the replayed route, leaving ``remaining`` frames if it can, or mapped waypoints) at least
    ``min_distance`` metres from ``pose``, else the farthest of them; the replay (if any)
    goes on from the chosen one."""
    best, best_d, state = None, -1.0, None
    for _ in range(tries):
        candidate = (
            start_pose_random(world, mapped) if drive is None
            else drive.start(world.rng, mapped, remaining=remaining)
        )
        d = float(np.hypot(*(candidate[:2] - pose[:2])))
        if d > best_d:
            best, best_d = candidate, d
            state = None if drive is None else drive.index
        if d >= min_distance:
            break
    if drive is not None:
        drive.index = state
    return best


def start_pose_random(world: World, mapped: Callable[[np.ndarray], np.ndarray] | None = None) -> np.ndarray:
    """A random free pose among the building's waypoints (any place), random heading.

    Args:
        world: the simulated robot.
        mapped: ``(N, 2) world xy -> (N,) bool``, the points the map knows as free; the pose
            is drawn among the waypoints it accepts (all of them when it accepts none).
    """
    wp = np.asarray(world.building.waypoints, np.float64)
    if mapped is not None:
        ok = np.asarray(mapped(wp[:, :2]), bool)
        if ok.any():
            wp = wp[ok]
    k = int(world.rng.integers(len(wp)))
    return np.array([wp[k, 0], wp[k, 1], float(world.rng.uniform(-math.pi, math.pi))])


def _first_converged(ok: np.ndarray, frames: int) -> int | None:
    """The first frame of the first ``frames`` frames in a row where ``ok`` holds."""
    run = 0
    for i, good in enumerate(ok):
        run = run + 1 if good else 0
        if run >= frames:
            return i - frames + 1
    return None


def map_spec(building: Any, resolution: float) -> GridSpec:
    """The world grid covering the building, 1 m margin."""
    spec = GridSpec.of_building(building, margin=1.0)
    if abs(spec.resolution - resolution) < 1e-9:
        return spec
    x0, y0 = spec.origin
    return GridSpec.covering(x0, y0, x0 + spec.cols * spec.resolution, y0 + spec.rows * spec.resolution, resolution)

