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
from fieldnav.core.outcomes import OscillationCounter, TrapDetector
from fieldnav.sim.presets import Preset
from fieldnav.core.scene import Scene
from fieldnav.services.planner.params import ControllerParams
from fieldnav.services.planner.perception import Perception
from fieldnav.services.planner.registry import get_navigator, new_state
from fieldnav.services.radio.packet import encode_frame
from fieldnav.services.robot_emu.robot import EmulatedRobot
from fieldnav.services.vision.config import load_vision_config
from fieldnav.sim.vision_worker import cached_renderer, make_vision
from fieldnav.core.world import ROBOT_RADIUS_MM, CollisionCounter, clearance_mm

TICK_NS = 10_000_000            # the firmware's 10 ms timer tick
TICK_S = TICK_NS / 1e9
REACH_TOLERANCE_MM = 40.0       # body within this of the goal disc counts as reached
BITS_PER_BYTE = 10              # 8N1 on the radio's UART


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
                   preset: Preset, robot_id: int) -> Perception:
    """Perfect perception (``--truth``), with the preset's pose noise if it has any."""
    state = robot
    x = state.x_mm + rng.normal(0.0, preset.position_sigma_mm) if preset.position_sigma_mm else state.x_mm
    y = state.y_mm + rng.normal(0.0, preset.position_sigma_mm) if preset.position_sigma_mm else state.y_mm
    th = state.theta_rad + rng.normal(0.0, preset.heading_sigma_rad) if preset.heading_sigma_rad else state.theta_rad
    return Perception.from_scene(scene, (x, y, th), t_s)


def add_pose_noise(poses: FieldPoses, rng: np.random.Generator, preset: Preset) -> FieldPoses:
    if not (preset.position_sigma_mm or preset.heading_sigma_rad):
        return poses
    for robot in poses.robots:
        robot.x_mm += rng.normal(0.0, preset.position_sigma_mm)
        robot.y_mm += rng.normal(0.0, preset.position_sigma_mm)
        robot.theta_rad += rng.normal(0.0, preset.heading_sigma_rad)
    return poses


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
    rng = np.random.default_rng(seed)
    params = params.replace(max_speed_mm_s=min(params.max_speed_mm_s, preset.top_speed_mm_s))
    decide = get_navigator(navigator)
    state = new_state()
    start = scene.robots[0]
    robot = EmulatedRobot(start.id, start.x_mm, start.y_mm, start.theta_rad)
    camera_scene = replace(scene, camera=replace(scene.camera, noise_sigma=preset.camera_noise_sigma))
    vision_config = load_vision_config()
    frame_period_ns = int(round(1e9 / preset.camera_fps))
    delay_ns = int(round(preset.vision_delay_s * 1e9))
    # Vision first: a worker builds its renderer of the scene while this process builds its own.
    vision = None if truth else make_vision(camera_scene, seed, vision_config, [start.id],
                                            pipelined=pipelined and delay_ns >= frame_period_ns)
    try:
        need_frames = not truth or record_dir is not None
        renderer = cached_renderer(camera_scene, vision_config.marker, seed) if need_frames else None
        return _run(scene, navigator, params, preset, seed, truth, variant_label, record_dir, movie, progress,
                    wall_start, rng, decide, state, start, robot, renderer, vision, frame_period_ns, delay_ns)
    finally:
        if vision is not None:
            vision.close()


def _run(scene, navigator, params, preset, seed, truth, variant_label, record_dir, movie, progress,
         wall_start, rng, decide, state, start, robot, renderer, vision, frame_period_ns, delay_ns) -> RunResult:
    recorder = None
    limit_ns = int(scene.time_limit_s * 1e9)
    events: list = []                      # (time_ns, order, kind, payload)
    order = itertools.count()
    collisions = CollisionCounter()
    trap = TrapDetector()
    oscillation = OscillationCounter()
    path_mm = 0.0
    last_xy = (start.x_mm, start.y_mm)
    frames = 0
    path: list[tuple[float, float, float, float]] = []
    radio_seq = 0
    outcome = "timeout"
    latest_trace: ControllerTrace | None = None
    next_frame_ns = 0
    t_ns = 0
    wheel_base_mm = params.wheel_base_mm
    # Hoisted out of the 10 ms loop: the goal, and the obstacles if none of them moves.
    moving = any(o.motion is not None for o in scene.obstacles)
    static_obstacles = scene.obstacles
    goal_x, goal_y = scene.goal
    goal_reach_mm = ROBOT_RADIUS_MM + scene.goal_radius_mm       # gap = centre distance minus both radii

    while t_ns <= limit_ns:
        # 1. Camera frame at this instant: what the world looks like now.
        if t_ns >= next_frame_ns:
            t_s = t_ns / 1e9
            frames += 1
            path.append((t_s, robot.x_mm, robot.y_mm, robot.theta_rad))
            # What moved; vision composes the frame from it (vision_worker.py).
            patches = None if renderer is None else renderer.draw_moving([robot], t_s)
            if record_dir is not None:
                image = renderer.compose(patches)
                if recorder is None:
                    from fieldnav.runfolder.recorder import RunRecorder
                    recorder = RunRecorder(record_dir, image.copy(), scene.camera.mm_per_px, preset.camera_fps,
                                           goal_mm=scene.goal, goal_radius_mm=scene.goal_radius_mm,
                                           sensor_range_mm=params.sensor_range_mm,
                                           sensor_half_angle_rad=params.sensor_half_angle_rad, movie=movie)
                s = robot
                recorder.add_frame(image, t_s, (s.x_mm, s.y_mm, s.theta_rad), latest_trace)
            if truth:
                seen = perceive_truth(scene, robot, t_s, rng, preset, start.id)
            else:
                seen = vision.submit(patches, t_ns, frames)   # a ticket: the poses are read when due
            heapq.heappush(events, (t_ns + delay_ns, next(order), "perception", (t_ns, seen)))
            next_frame_ns += frame_period_ns

        # 2. Whatever is due: poses reach the planner, radio bytes reach the robot.
        while events and events[0][0] <= t_ns:
            _, _, kind, payload = heapq.heappop(events)
            if kind == "perception":
                stamp_ns, perception = payload
                if not truth:
                    perception = Perception.from_poses(add_pose_noise(vision.result(perception), rng, preset),
                                                       start.id)
                if perception is None:
                    command = (start.id, 0.0, 0.0, "stop")
                else:
                    decision = decide(perception, params, state, stamp_ns / 1e9)
                    command = (start.id, decision.vl_mm_s, decision.vr_mm_s, decision.ctrl)
                    latest_trace = ControllerTrace(seq=frames, stamp_ns=stamp_ns, robot_id=start.id,
                                                   **decision.trace)
                    if recorder is not None:
                        recorder.add_trace(stamp_ns / 1e9, latest_trace)
                radio_seq = (radio_seq + 1) & 0xFF
                data = encode_frame([command], radio_seq)
                if preset.command_loss and rng.random() < preset.command_loss:
                    continue  # lost on the air
                air_ns = int(len(data) * BITS_PER_BYTE / preset.baud * 1e9)
                heapq.heappush(events, (t_ns + air_ns, next(order), "bytes", data))
            elif kind == "bytes":
                robot.feed(payload)

        # 3. One firmware tick: PI loop, motors, kinematics.
        robot.step(TICK_S)
        t_ns += TICK_NS
        x, y = robot.x_mm, robot.y_mm
        path_mm += math.hypot(x - last_xy[0], y - last_xy[1])
        last_xy = (x, y)
        t_s = t_ns / 1e9
        clearance = clearance_mm(scene.obstacles_at(t_s) if moving else static_obstacles, x, y)
        touching = collisions.update(clearance)
        vl, vr = robot.measured_wheels_mm_s()
        oscillation.update((vr - vl) / wheel_base_mm)
        if recorder is not None:
            recorder.add_truth(t_s, x, y, robot.theta_rad, vl, vr, clearance, touching)
        gap = math.hypot(goal_x - x, goal_y - y) - goal_reach_mm
        if touching:
            outcome = "collided"
            break
        if gap <= REACH_TOLERANCE_MM:
            outcome = "reached"
            break
        if t_ns % 100_000_000 == 0:
            if trap.update(t_s, gap, path_mm, x, y):
                outcome = "trapped"
                break
            if progress is not None:
                progress(t_s, scene.time_limit_s)

    result = RunResult(
        scenario=scene.name, variant=variant_label or navigator, preset=preset.name, seed=seed,
        outcome=outcome, time_s=t_ns / 1e9, path_mm=path_mm, min_clearance_mm=collisions.min_clearance_mm,
        oscillations_per_m=oscillation.per_metre(path_mm), frames=frames,
        wall_s=time.perf_counter() - wall_start, path=np.array(path).reshape(-1, 4),
    )
    if recorder is not None:
        recorder.finish(result.as_dict())
    return result
