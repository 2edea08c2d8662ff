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
from fieldnav.core.outcomes import OscillationCounter, RobotJudge, field_edge_clearance_mm
from fieldnav.core.body import ROBOT_RADIUS_MM
from fieldnav.core.scene import RobotStart, Scene
from fieldnav.core.topology import Rates
from fieldnav.core.world import ObstacleTimeline, StillMemo
from fieldnav.services.field_emu.ball import BallState, Pusher, step_ball
from fieldnav.services.planner.chase import BALL_HOME_MM
from fieldnav.services.planner.params import ControllerParams
from fieldnav.services.planner.perception import Perception
from fieldnav.services.planner.planning import perceive, plan_robot, with_goal
from fieldnav.services.planner.registry import get_navigator, new_state
from fieldnav.services.radio.scheduler import LinkScheduler, air_time_s
from fieldnav.services.robot_emu.firmware import TICK_MS
from fieldnav.services.robot_emu.robot import EmulatedRobot
from fieldnav.services.vision.config import load_vision_config, with_id_patterns
from fieldnav.sim.cameras import FusedVision, SeveralCameras
from fieldnav.sim.presets import Preset
from fieldnav.sim.vision_worker import cached_renderer, make_vision

TICK_NS = TICK_MS * 1_000_000     # the firmware's timer tick, from its C code
TICK_S = TICK_NS / 1e9
TRAP_CHECK_NS = 100_000_000       # the trap judge is asked every 100 ms of simulated time


@dataclass
class RobotResult:
    """One robot's part of a run."""

    id: int
    outcome: str                 # reached | collided | trapped | timeout | unfinished (the run ended for another)
    time_s: float                # when it reached, or when the run ended
    path_mm: float
    min_clearance_mm: float

    def as_dict(self) -> dict:
        return {"id": self.id, "outcome": self.outcome, "time_s": round(self.time_s, 2),
                "path_mm": round(self.path_mm, 1),
                "min_clearance_mm": round(self.min_clearance_mm, 1) if math.isfinite(self.min_clearance_mm) else None}


@dataclass
class RunResult:
    scenario: str
    variant: str
    preset: str
    seed: int
    outcome: str                 # reached (every robot) | collided | trapped | timeout
    time_s: float
    path_mm: float               # every robot's together
    min_clearance_mm: float      # the least of any robot's
    oscillations_per_m: float
    frames: int
    wall_s: float
    # (N, 4): t_s, x_mm, y_mm, theta_rad of the first robot's true pose at every camera frame.
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    robots: list[RobotResult] = field(default_factory=list)
    ball_mm: tuple[float, float] | None = None   # where the ball lay at the end (scenes with a [ball])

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
            "robots": [r.as_dict() for r in self.robots],
            **({"ball_mm": [round(v, 1) for v in self.ball_mm]} if self.ball_mm is not None else {}),
        }


def perceive_truth(scene: Scene, robot: EmulatedRobot, others: list[EmulatedRobot], t_s: float,
                   rng: np.random.Generator, preset: Preset) -> Perception:
    """Perfect perception (``--truth``), with the preset's pose noise if it has any; the other
    robots are circular obstacles where they truly are."""
    x = robot.x_mm + rng.normal(0.0, preset.position_sigma_mm) if preset.position_sigma_mm else robot.x_mm
    y = robot.y_mm + rng.normal(0.0, preset.position_sigma_mm) if preset.position_sigma_mm else robot.y_mm
    th = robot.theta_rad + rng.normal(0.0, preset.heading_sigma_rad) if preset.heading_sigma_rad else robot.theta_rad
    return Perception.from_scene(scene, (x, y, th, *true_velocity(robot), robot.robot_id), t_s,
                                 other_robots=[(o.x_mm, o.y_mm, o.theta_rad, *true_velocity(o), o.robot_id)
                                               for o in others], robot_omega_rad_s=true_turn_rate(robot))


def true_velocity(robot: EmulatedRobot) -> tuple[float, float]:
    """The robot's velocity in the field frame (mm/s), from its wheels' true speeds (2.3.1)."""
    v = 0.5 * (robot.true_vl_mm_s + robot.true_vr_mm_s)
    return v * math.cos(robot.theta_rad), v * math.sin(robot.theta_rad)


def true_turn_rate(robot: EmulatedRobot) -> float:
    """The robot's turn rate (rad/s), from its wheels' true speeds (2.3.1)."""
    return (robot.true_vr_mm_s - robot.true_vl_mm_s) / robot.params.wheel_base_mm


def add_pose_noise(poses: FieldPoses, rng: np.random.Generator, preset: Preset) -> FieldPoses:
    if not (preset.position_sigma_mm or preset.heading_sigma_rad):
        return poses
    for robot in poses.robots:
        robot.x_mm += rng.normal(0.0, preset.position_sigma_mm)
        robot.y_mm += rng.normal(0.0, preset.position_sigma_mm)
        robot.theta_rad += rng.normal(0.0, preset.heading_sigma_rad)
    return poses


@dataclass
class RunRobot:
    """One robot of the run: its emulation, its planner's memory and its judge."""

    start: RobotStart
    emulated: EmulatedRobot
    judge: RobotJudge
    state: object = field(default_factory=new_state)
    oscillation: OscillationCounter = field(default_factory=OscillationCounter)
    latest_trace: ControllerTrace | None = None
    outcome: str | None = None
    still_memo: StillMemo = field(default_factory=StillMemo)   # its last look at the still obstacles


@dataclass
class LockstepWorld:
    """Everything one run steps: the scene, its robots, the radio's state, the camera and
    vision, the clock and the queue of what is due."""

    scene: Scene
    preset: Preset
    params: ControllerParams
    navigator: Callable
    truth: bool
    rng: np.random.Generator
    robots: list[RunRobot]
    radio: LinkScheduler                 # one link carries every robot's commands
    renderer: object | None              # draws what moves (None: no frames needed)
    vision: object | None                # sees the frames (None with --truth)
    frame_period_ns: int
    delay_ns: int
    events: list = field(default_factory=list)      # heap of (time_ns, order, kind, payload)
    order: itertools.count = field(default_factory=itertools.count)
    t_ns: int = 0
    next_frame_ns: int = 0
    frames: int = 0
    path: list = field(default_factory=list)        # (t_s, x_mm, y_mm, theta_rad) of the first robot, per frame
    recorder: object | None = None
    ball: BallState | None = None                   # the scene's ball, pushed by the robots (field_emu/ball.py)
    # The radio's scheduler has nothing to send or drop before this tick (LinkScheduler.quiet_until_s);
    # a new command makes it ask again at once.
    radio_quiet_until_ns: int = 0

    def due(self, time_ns: int, kind: str, payload) -> None:
        heapq.heappush(self.events, (time_ns, next(self.order), kind, payload))


def run_scenario(scene: Scene, *, navigator: str = "thesis", params: ControllerParams, preset: Preset,
                 seed: int = 0, truth: bool = False, variant_label: str | None = None,
                 record_dir: Path | None = None, movie: bool = True, pipelined: bool = True,
                 progress: Callable[[float, float], None] | None = None) -> RunResult:
    """Runs one scene until every robot reaches its goal, one collides or is trapped, or time runs out.

    Every robot of the scene is driven by the same navigator through the same pure
    steps as the live services; each is the others' moving obstacle, and a robot
    touching another is a collision. ``record_dir`` writes a run folder there for the
    first robot (``movie=False`` leaves out the movie, the slowest part of it).
    ``pipelined`` lets vision work on the other core while the runner drives the
    robots to the next frame, where the preset's vision delay leaves time for it
    (vision_worker.py); the run comes out the same either way.
    """
    wall_start = time.perf_counter()
    params = params.replace(max_speed_mm_s=min(params.max_speed_mm_s, preset.top_speed_mm_s))
    ids = [r.id for r in scene.robots]
    camera_scene = replace(scene, camera=replace(scene.camera, noise_sigma=preset.camera_noise_sigma))
    vision_config = load_vision_config()
    if scene.id_patterns:        # the robots wear id patterns, and vision reads them
        vision_config = with_id_patterns(vision_config, ids)
    if scene.ball is not None:   # vision tells the ball from the goal by size (services/vision/ball.py)
        vision_config = replace(vision_config, ball_max_radius_mm=ball_size_limit_mm(scene))
    frame_period_ns = int(round(1e9 / preset.camera_fps))
    delay_ns = int(round(preset.vision_delay_s * 1e9))
    need_frames = not truth or record_dir is not None
    if camera_scene.cameras:   # several cameras, each its own view and vision, then fusion (cameras.py)
        renderer = SeveralCameras(camera_scene, vision_config.marker, seed) if need_frames else None
        vision = None if truth else FusedVision(renderer, vision_config, ids)
    else:
        # Vision first: a worker builds its renderer of the scene while this process builds its own.
        vision = None if truth else make_vision(camera_scene, seed, vision_config, ids,
                                                pipelined=pipelined and delay_ns >= frame_period_ns)
    try:
        if not camera_scene.cameras:
            renderer = cached_renderer(camera_scene, vision_config.marker, seed) if need_frames else None
        robots = [RunRobot(start, EmulatedRobot(start.id, start.x_mm, start.y_mm, start.theta_rad),
                           RobotJudge(start.id, *scene.target_of(start), last_xy=(start.x_mm, start.y_mm)))
                  for start in scene.robots]
        world = LockstepWorld(
            scene=scene, preset=preset, params=params, navigator=get_navigator(navigator), truth=truth,
            rng=np.random.default_rng(seed), robots=robots,
            radio=LinkScheduler(ids, baud=preset.baud, max_hz=Rates().radio_max_hz),
            renderer=renderer,
            vision=vision, frame_period_ns=frame_period_ns, delay_ns=delay_ns,
            ball=None if scene.ball is None else BallState.from_scene(scene.ball))
        outcome = _run(world, record_dir, movie, progress)
        return _result(world, outcome, variant_label or navigator, seed, wall_start)
    finally:
        if vision is not None:
            vision.close()


def _result(w: LockstepWorld, outcome: str, variant: str, seed: int, wall_start: float) -> RunResult:
    end_s = w.t_ns / 1e9
    per_robot = [RobotResult(r.start.id, r.outcome or ("timeout" if outcome == "timeout" else "unfinished"),
                             r.judge.reached_s if r.judge.reached_s is not None else end_s,
                             r.judge.path_mm, r.judge.collisions.min_clearance_mm) for r in w.robots]
    path_mm = sum(r.judge.path_mm for r in w.robots)
    turns = sum(r.oscillation.changes for r in w.robots)
    result = RunResult(
        scenario=w.scene.name, variant=variant, preset=w.preset.name, seed=seed, outcome=outcome,
        time_s=end_s, path_mm=path_mm, min_clearance_mm=min(r.min_clearance_mm for r in per_robot),
        oscillations_per_m=turns / (path_mm / 1000.0) if path_mm > 1.0 else 0.0, frames=w.frames,
        wall_s=time.perf_counter() - wall_start, path=np.array(w.path).reshape(-1, 4), robots=per_robot,
        ball_mm=None if w.ball is None else (w.ball.x_mm, w.ball.y_mm))
    if w.recorder is not None:
        w.recorder.finish(result.as_dict())
    return result


def _camera_frame(w: LockstepWorld, record_dir: Path | None, movie: bool) -> None:
    """A camera frame at this instant: what the world looks like now, seen after the vision delay."""
    t_s = w.t_ns / 1e9
    w.frames += 1
    emulated = [r.emulated for r in w.robots]
    first = emulated[0]
    w.path.append((t_s, first.x_mm, first.y_mm, first.theta_rad))
    # What moved, drawn here where the recorder wants the picture; vision composes the
    # frame from it, or draws it where it has the time (vision_worker.py).
    patches = w.renderer.draw_moving(emulated, t_s, w.ball) if record_dir is not None else None
    if record_dir is not None:
        image = w.renderer.compose(patches)
        if w.recorder is None:
            from fieldnav.runfolder.recorder import RunRecorder
            goal_mm, goal_radius_mm = w.scene.target_of(w.robots[0].start)
            w.recorder = RunRecorder(record_dir, image.copy(), w.scene.camera.mm_per_px, w.preset.camera_fps,
                                     goal_mm=goal_mm, goal_radius_mm=goal_radius_mm,
                                     sensor_range_mm=w.params.sensor_range_mm,
                                     sensor_half_angle_rad=w.params.sensor_half_angle_rad, movie=movie)
        w.recorder.add_frame(image, t_s, (first.x_mm, first.y_mm, first.theta_rad), w.robots[0].latest_trace)
    if w.truth:
        seen = [perceive_truth(w.scene, r, [o for o in emulated if o is not r], t_s, w.rng, w.preset)
                for r in emulated]
        if w.ball is not None:
            for perception in seen:
                perception.ball_xy_mm = (w.ball.x_mm, w.ball.y_mm)
    else:
        # A ticket: the poses are read when due.
        seen = (w.vision.submit(patches, w.t_ns, w.frames) if patches is not None else
                w.vision.submit_moment(emulated, t_s, w.ball, w.t_ns, w.frames))
    w.due(w.t_ns + w.delay_ns, "perception", (w.t_ns, seen))
    w.next_frame_ns += w.frame_period_ns


def _plan(w: LockstepWorld, stamp_ns: int, seen) -> None:
    """Poses reach the planner: the same planning step as the live service, the commands to the radio."""
    poses = None if w.truth else add_pose_noise(w.vision.result(seen), w.rng, w.preset)
    age_s = (w.t_ns - stamp_ns) / 1e9     # the vision delay, as the live planner measures it by the stamp
    for i, robot in enumerate(w.robots):
        robot_id, goal_mm = robot.start.id, robot.start.goal_mm
        if w.truth:
            perception = with_goal(seen[i], goal_mm)
            perception.age_s = age_s
        else:
            perception = perceive(poses, robot_id, goal_mm, field_size_mm=w.scene.field_size_mm, age_s=age_s)
        command, trace = plan_robot(w.navigator, w.params, robot.state, perception, robot_id, w.frames, stamp_ns)
        if trace is not None:
            robot.latest_trace = trace
            if w.recorder is not None and i == 0:
                w.recorder.add_trace(stamp_ns / 1e9, trace)
        w.radio.offer(command, w.t_ns / 1e9)
    w.radio_quiet_until_ns = 0


def _transmit(w: LockstepWorld) -> None:
    """The radio's link scheduler, as the live radio runs it: a frame when the channel is free."""
    now_s = w.t_ns / 1e9
    frame = w.radio.next_frame(now_s, w.t_ns)
    if frame is not None:
        w.radio.sent(frame, now_s)
    quiet_s = w.radio.quiet_until_s()   # infinite with nothing pending: then nothing asks
    w.radio_quiet_until_ns = math.ceil(quiet_s * 1e9) if quiet_s < math.inf else 0
    if frame is None:
        return
    if w.preset.command_loss and w.rng.random() < w.preset.command_loss:
        return  # lost on the air
    w.due(w.t_ns + int(air_time_s(len(frame.data), w.preset.baud) * 1e9), "bytes", frame.data)


def ball_size_limit_mm(scene: Scene) -> float:
    """Vision's size limit between the ball and the goal: halfway between their radii."""
    ball_r = scene.ball.radius_mm
    return 0.5 * (ball_r + scene.goal_radius_mm) if scene.goal is not None else 1.5 * ball_r


def ball_home(w: LockstepWorld) -> bool:
    """The ball lies at the first robot's target (a scene with a ball is a chase: the run
    is reached when the ball is home, whatever the robots' own targets)."""
    (gx, gy), _ = w.scene.target_of(w.robots[0].start)
    return math.hypot(w.ball.x_mm - gx, w.ball.y_mm - gy) <= BALL_HOME_MM


def robot_gaps_mm(positions: list[tuple[float, float]]) -> list[float]:
    """Gap between each robot's body and the nearest other robot's (negative: touching;
    infinite for a robot alone), from their (x_mm, y_mm): each pair's distance once."""
    nearest = [math.inf] * len(positions)
    for i, (xi, yi) in enumerate(positions):
        for j in range(i + 1, len(positions)):
            distance = math.hypot(positions[j][0] - xi, positions[j][1] - yi)
            if distance < nearest[i]:    # min() without its call: every pair, every tick
                nearest[i] = distance
            if distance < nearest[j]:
                nearest[j] = distance
    return [d - 2.0 * ROBOT_RADIUS_MM for d in nearest]


def _run(w: LockstepWorld, record_dir: Path | None, movie: bool,
         progress: Callable[[float, float], None] | None) -> str:
    scene, robots = w.scene, w.robots
    emulated = [r.emulated for r in robots]
    limit_ns = int(scene.time_limit_s * 1e9)
    wheel_base_mm = w.params.wheel_base_mm
    # The judge's obstacles, made ready once for the 10 ms loop.
    obstacle_timeline = ObstacleTimeline(scene.obstacles)
    field_size = scene.field_size_mm
    half_field = (field_size[0] / 2.0, field_size[1] / 2.0)
    # The recorder wants every clearance exact; the judge alone only those up to its least so far.
    exact_always = record_dir is not None
    tickers = [robot.ticker() for robot in emulated]
    several = len(emulated) > 1     # robots that can touch each other
    judged = [(run_robot, run_robot.emulated, run_robot.judge, run_robot.judge.collisions, run_robot.still_memo,
               run_robot.oscillation) for run_robot in robots]
    while w.t_ns <= limit_ns:
        if w.t_ns >= w.next_frame_ns:
            _camera_frame(w, record_dir, movie)
        # Whatever is due: poses reach the planner, radio bytes reach the robots.
        while w.events and w.events[0][0] <= w.t_ns:
            _, _, kind, payload = heapq.heappop(w.events)
            if kind == "perception":
                _plan(w, *payload)
            else:
                for robot in emulated:
                    robot.feed(payload)
        if w.radio.pending and w.t_ns >= w.radio_quiet_until_ns:
            _transmit(w)
        # One firmware tick for each robot: PI loop, motors, kinematics; then the judge.
        for tick in tickers:
            tick()
        if w.ball is not None:   # pushed by whoever touches it; touching the ball is no collision
            w.ball = step_ball(w.ball, TICK_S, [Pusher(r.x_mm, r.y_mm, *true_velocity(r)) for r in emulated],
                               half_field)
        w.t_ns += TICK_NS
        t_s = w.t_ns / 1e9
        obstacles = obstacle_timeline.at(t_s)
        touched = reached = False
        gaps = robot_gaps_mm([(robot.x_mm, robot.y_mm) for robot in emulated]) if several else None
        for i, (run_robot, robot, judge, collisions, still_memo, oscillation) in enumerate(judged):
            x, y = robot.x_mm, robot.y_mm
            # The field's edge is a wall: leaving the camera's view is a collision.
            # The judge keeps the least clearance and whether it is below zero: above both, the
            # exact figure changes nothing, and the recorder is the only one to want it.
            least_mm = collisions.min_clearance_mm
            exact_up_to_mm = math.inf if exact_always else (least_mm if least_mm > 0.0 else 0.0)
            clearance = obstacles.clearance_mm(x, y, exact_up_to_mm, still_memo)
            edge_mm = field_edge_clearance_mm(field_size, x, y)
            if edge_mm < clearance:   # min() without its call, as below: these run every tick
                clearance = edge_mm
            if gaps is not None and gaps[i] < clearance:
                clearance = gaps[i]
            touching = judge.update(t_s, x, y, clearance)
            vl, vr = robot.measured_wheels_mm_s()
            oscillation.update((vr - vl) / wheel_base_mm)
            if w.recorder is not None and i == 0:
                w.recorder.add_truth(t_s, x, y, robot.theta_rad, vl, vr, clearance, touching)
            if touching:
                run_robot.outcome = "collided"
                touched = True
            elif run_robot.outcome is None and judge.reached_s is not None:
                run_robot.outcome = reached = "reached"
        if touched:
            return "collided"
        if w.ball is not None and ball_home(w):   # a chase: done when the ball is home
            robots[0].outcome = "reached"
            return "reached"
        # The last robot to reach its goal ends the run (asked only when one has just reached it).
        if reached and w.ball is None and all(r.outcome == "reached" for r in robots):
            return "reached"
        if w.t_ns % TRAP_CHECK_NS == 0:
            trapped = [r for r in robots if r.outcome is None and r.judge.trapped(t_s)]
            if trapped:
                for r in trapped:
                    r.outcome = "trapped"
                return "trapped"
            if progress is not None:
                progress(t_s, scene.time_limit_s)
    for r in robots:
        if r.outcome is None:
            r.outcome = "timeout"
    return "timeout"
