"""The lockstep runner: the whole loop in one process on a simulated clock.

The same pure code as the live services — renderer, vision pipeline, navigator,
packet encoder, the firmware's C code, motor model and kinematics — stepped by one
clock: 10 ms firmware ticks, camera frames at the preset's rate, poses delivered
after the preset's vision delay, radio frames delivered after their air time.
Deterministic for a given seed; far faster than real time, because nothing waits.
"""
from __future__ import annotations

import heapq
import itertools
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

from fieldnav.core.messages import ControllerTrace, FieldPoses
from fieldnav.core.outcomes import OscillationCounter, RobotJudge
from fieldnav.core.scene import Scene
from fieldnav.core.topology import Rates
from fieldnav.core.world import clearance_mm
from fieldnav.services.planner.params import ControllerParams
from fieldnav.services.planner.perception import Perception
from fieldnav.services.planner.planning import perceive, plan_robot
from fieldnav.services.planner.registry import get_navigator, new_state
from fieldnav.services.radio.scheduler import LinkScheduler, air_time_s
from fieldnav.services.robot_emu.firmware import TICK_MS
from fieldnav.services.robot_emu.robot import EmulatedRobot
from fieldnav.services.vision.config import load_vision_config
from fieldnav.sim.presets import Preset
from fieldnav.sim.vision_worker import cached_renderer, make_vision

TICK_NS = TICK_MS * 1_000_000     # the firmware's timer tick, from its C code
TICK_S = TICK_NS / 1e9
TRAP_CHECK_NS = 100_000_000       # the trap judge is asked every 100 ms of simulated time


@dataclass
class RunResult:
    scenario: str
    variant: str
    preset: str
    seed: int
    outcome: str                 # reached | collided | trapped | timeout
    time_s: float
    path_mm: float
    min_clearance_mm: float
    oscillations_per_m: float
    frames: int
    wall_s: float
    # (N, 4): t_s, x_mm, y_mm, theta_rad of the true pose at every camera frame.
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))

    @property
    def speedup(self) -> float:
        return self.time_s / self.wall_s if self.wall_s > 0 else math.inf

    def as_dict(self) -> dict:
        return {
            "scenario": self.scenario, "variant": self.variant, "preset": self.preset, "seed": self.seed,
            "outcome": self.outcome, "time_s": round(self.time_s, 2), "path_mm": round(self.path_mm, 1),
            "min_clearance_mm": round(self.min_clearance_mm, 1) if math.isfinite(self.min_clearance_mm) else None,
            "oscillations_per_m": round(self.oscillations_per_m, 3),
            "frames": self.frames, "wall_s": round(self.wall_s, 3), "speedup": round(self.speedup, 1),
        }


def perceive_truth(scene: Scene, robot: EmulatedRobot, t_s: float, rng: np.random.Generator,
                   preset: Preset) -> Perception:
    """Perfect perception (``--truth``), with the preset's pose noise if it has any."""
    x = robot.x_mm + rng.normal(0.0, preset.position_sigma_mm) if preset.position_sigma_mm else robot.x_mm
    y = robot.y_mm + rng.normal(0.0, preset.position_sigma_mm) if preset.position_sigma_mm else robot.y_mm
    th = robot.theta_rad + rng.normal(0.0, preset.heading_sigma_rad) if preset.heading_sigma_rad else robot.theta_rad
    return Perception.from_scene(scene, (x, y, th), t_s)


def add_pose_noise(poses: FieldPoses, rng: np.random.Generator, preset: Preset) -> FieldPoses:
    if not (preset.position_sigma_mm or preset.heading_sigma_rad):
        return poses
    for robot in poses.robots:
        robot.x_mm += rng.normal(0.0, preset.position_sigma_mm)
        robot.y_mm += rng.normal(0.0, preset.position_sigma_mm)
        robot.theta_rad += rng.normal(0.0, preset.heading_sigma_rad)
    return poses


@dataclass
class LockstepWorld:
    """Everything one run steps: the scene and its judge, the robot, the planner's and the
    radio's state, the camera and vision, the clock and the queue of what is due."""

    scene: Scene
    preset: Preset
    params: ControllerParams
    navigator: Callable
    truth: bool
    rng: np.random.Generator
    robot: EmulatedRobot
    judge: RobotJudge
    radio: LinkScheduler
    renderer: object | None              # draws what moves (None: no frames needed)
    vision: object | None                # sees the frames (None with --truth)
    frame_period_ns: int
    delay_ns: int
    state: object = field(default_factory=new_state)
    oscillation: OscillationCounter = field(default_factory=OscillationCounter)
    events: list = field(default_factory=list)      # heap of (time_ns, order, kind, payload)
    order: itertools.count = field(default_factory=itertools.count)
    t_ns: int = 0
    next_frame_ns: int = 0
    frames: int = 0
    path: list = field(default_factory=list)        # (t_s, x_mm, y_mm, theta_rad) at every camera frame
    latest_trace: ControllerTrace | None = None
    recorder: object | None = None

    def due(self, time_ns: int, kind: str, payload) -> None:
        heapq.heappush(self.events, (time_ns, next(self.order), kind, payload))


def run_scenario(scene: Scene, *, navigator: str = "thesis", params: ControllerParams, preset: Preset,
                 seed: int = 0, truth: bool = False, variant_label: str | None = None,
                 record_dir: Path | None = None, movie: bool = True, pipelined: bool = True,
                 progress: Callable[[float, float], None] | None = None) -> RunResult:
    """Runs one scene until the robot reaches the goal, collides, is trapped or times out.

    Only the first robot of the scene is driven and judged. ``record_dir`` writes a run
    folder there (``movie=False`` leaves out the movie, the slowest part of it).
    ``pipelined`` lets vision work on the other core while the runner drives the
    robot to the next frame, where the preset's vision delay leaves time for it
    (vision_worker.py); the run comes out the same either way.
    """
    wall_start = time.perf_counter()
    params = params.replace(max_speed_mm_s=min(params.max_speed_mm_s, preset.top_speed_mm_s))
    start = scene.robots[0]
    camera_scene = replace(scene, camera=replace(scene.camera, noise_sigma=preset.camera_noise_sigma))
    vision_config = load_vision_config()
    frame_period_ns = int(round(1e9 / preset.camera_fps))
    delay_ns = int(round(preset.vision_delay_s * 1e9))
    # Vision first: a worker builds its renderer of the scene while this process builds its own.
    vision = None if truth else make_vision(camera_scene, seed, vision_config, [start.id],
                                            pipelined=pipelined and delay_ns >= frame_period_ns)
    try:
        need_frames = not truth or record_dir is not None
        world = LockstepWorld(
            scene=scene, preset=preset, params=params, navigator=get_navigator(navigator), truth=truth,
            rng=np.random.default_rng(seed), robot=EmulatedRobot(start.id, start.x_mm, start.y_mm, start.theta_rad),
            judge=RobotJudge(start.id, scene.goal, scene.goal_radius_mm, last_xy=(start.x_mm, start.y_mm)),
            radio=LinkScheduler([start.id], baud=preset.baud, max_hz=Rates().radio_max_hz),
            renderer=cached_renderer(camera_scene, vision_config.marker, seed) if need_frames else None,
            vision=vision, frame_period_ns=frame_period_ns, delay_ns=delay_ns)
        outcome = _run(world, record_dir, movie, progress)
        result = RunResult(
            scenario=scene.name, variant=variant_label or navigator, preset=preset.name, seed=seed,
            outcome=outcome, time_s=world.t_ns / 1e9, path_mm=world.judge.path_mm,
            min_clearance_mm=world.judge.collisions.min_clearance_mm,
            oscillations_per_m=world.oscillation.per_metre(world.judge.path_mm), frames=world.frames,
            wall_s=time.perf_counter() - wall_start, path=np.array(world.path).reshape(-1, 4))
        if world.recorder is not None:
            world.recorder.finish(result.as_dict())
        return result
    finally:
        if vision is not None:
            vision.close()


def _camera_frame(w: LockstepWorld, record_dir: Path | None, movie: bool) -> None:
    """A camera frame at this instant: what the world looks like now, seen after the vision delay."""
    t_s = w.t_ns / 1e9
    w.frames += 1
    robot = w.robot
    w.path.append((t_s, robot.x_mm, robot.y_mm, robot.theta_rad))
    # What moved; vision composes the frame from it (vision_worker.py).
    patches = None if w.renderer is None else w.renderer.draw_moving([robot], t_s)
    if record_dir is not None:
        image = w.renderer.compose(patches)
        if w.recorder is None:
            from fieldnav.runfolder.recorder import RunRecorder
            w.recorder = RunRecorder(record_dir, image.copy(), w.scene.camera.mm_per_px, w.preset.camera_fps,
                                     goal_mm=w.scene.goal, goal_radius_mm=w.scene.goal_radius_mm,
                                     sensor_range_mm=w.params.sensor_range_mm,
                                     sensor_half_angle_rad=w.params.sensor_half_angle_rad, movie=movie)
        w.recorder.add_frame(image, t_s, (robot.x_mm, robot.y_mm, robot.theta_rad), w.latest_trace)
    if w.truth:
        seen = perceive_truth(w.scene, robot, t_s, w.rng, w.preset)
    else:
        seen = w.vision.submit(patches, w.t_ns, w.frames)   # a ticket: the poses are read when due
    w.due(w.t_ns + w.delay_ns, "perception", (w.t_ns, seen))
    w.next_frame_ns += w.frame_period_ns


def _plan(w: LockstepWorld, stamp_ns: int, seen) -> None:
    """Poses reach the planner: the same planning step as the live service, its command to the radio."""
    robot_id = w.robot.robot_id
    if w.truth:
        perception = seen
    else:
        perception = perceive(add_pose_noise(w.vision.result(seen), w.rng, w.preset), robot_id)
    command, trace = plan_robot(w.navigator, w.params, w.state, perception, robot_id, w.frames, stamp_ns)
    if trace is not None:
        w.latest_trace = trace
        if w.recorder is not None:
            w.recorder.add_trace(stamp_ns / 1e9, trace)
    w.radio.offer(command, w.t_ns / 1e9)


def _transmit(w: LockstepWorld) -> None:
    """The radio's link scheduler, as the live radio runs it: a frame when the channel is free."""
    now_s = w.t_ns / 1e9
    frame = w.radio.next_frame(now_s, w.t_ns)
    if frame is None:
        return
    w.radio.sent(frame, now_s)
    if w.preset.command_loss and w.rng.random() < w.preset.command_loss:
        return  # lost on the air
    w.due(w.t_ns + int(air_time_s(len(frame.data), w.preset.baud) * 1e9), "bytes", frame.data)


def _run(w: LockstepWorld, record_dir: Path | None, movie: bool,
         progress: Callable[[float, float], None] | None) -> str:
    scene, robot, judge = w.scene, w.robot, w.judge
    limit_ns = int(scene.time_limit_s * 1e9)
    wheel_base_mm = w.params.wheel_base_mm
    # Hoisted out of the 10 ms loop: the obstacles, if none of them moves.
    moving = any(o.motion is not None for o in scene.obstacles)
    static_obstacles = scene.obstacles
    while w.t_ns <= limit_ns:
        if w.t_ns >= w.next_frame_ns:
            _camera_frame(w, record_dir, movie)
        # Whatever is due: poses reach the planner, radio bytes reach the robot.
        while w.events and w.events[0][0] <= w.t_ns:
            _, _, kind, payload = heapq.heappop(w.events)
            if kind == "perception":
                _plan(w, *payload)
            else:
                robot.feed(payload)
        if w.radio.pending:
            _transmit(w)
        # One firmware tick: PI loop, motors, kinematics; then the judge.
        robot.step(TICK_S)
        w.t_ns += TICK_NS
        x, y = robot.x_mm, robot.y_mm
        t_s = w.t_ns / 1e9
        clearance = clearance_mm(scene.obstacles_at(t_s) if moving else static_obstacles, x, y)
        touching = judge.update(t_s, x, y, clearance)
        vl, vr = robot.measured_wheels_mm_s()
        w.oscillation.update((vr - vl) / wheel_base_mm)
        if w.recorder is not None:
            w.recorder.add_truth(t_s, x, y, robot.theta_rad, vl, vr, clearance, touching)
        if touching:
            return "collided"
        if judge.reached_s is not None:
            return "reached"
        if w.t_ns % TRAP_CHECK_NS == 0:
            if judge.trapped(t_s):
                return "trapped"
            if progress is not None:
                progress(t_s, scene.time_limit_s)
    return "timeout"
