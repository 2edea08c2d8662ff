"""``fieldnav planner``: ``field/poses`` in, ``robot/<id>/cmd`` (and its trace) out.

A thin shell around the navigator: it builds each robot's perception from the
newest poses, calls the navigator with the frame's time as the clock, and carries
the frame's ``stamp_ns`` onto the command. A robot that vision lost, or poses that
stop coming, get a stop command. The control plane (services/planner/control.py):
parameters change live through a ``ParamsChange`` query on ``params/planner``, answered
(the thesis's control dialog; ``fieldnav planner set obstacle_model=circles``); a
``control/halt`` stops robots at once and on every frame until resumed; a
``robot/<id>/goal`` replaces that robot's goal.
"""
from __future__ import annotations

import argparse
import threading
import time

from fieldnav.core.bus import Bus, BusOptions, Latest, add_bus_arguments, plain_loop, resolve_mode
from fieldnav.core.lifecycle import add_robots_argument, setup_logging, stop_event_on_signals
from fieldnav.core.control import HaltState, declare_params_queryable
from fieldnav.core.messages import FieldPoses, GoalRequest, HaltRequest, ParamsChange
from fieldnav.services.planner.control import (PlannerSettings, answer_change, field_goal_problem, goal_problem,
                                               robot_wheel_limit_mm_s)
from fieldnav.services.planner.field_walls import FieldFromView
from fieldnav.services.planner.params import load_params
from fieldnav.services.planner.planning import perceive, plan_robot, stop_command
from fieldnav.services.planner.registry import get_navigator, new_state
from fieldnav.core.tomlfields import FieldError

POSES_MAX_AGE_S = 0.5     # poses older than this are stale on arrival and dropped
POSES_TIMEOUT_S = 0.3     # no poses for this long: command the robots to stop
WAIT_PERIOD_S = 0.05
# Poses are planned in the Zenoh thread that delivers them (FIELDNAV_LOOP=plain: handed to
# the loop's thread, as before; docs/latency.md).
PLAN_ON_ARRIVAL = not plain_loop()


def parse_goal(text: str) -> tuple[int, tuple[float, float]]:
    """``2=650,-300`` -> (2, (650.0, -300.0)): robot 2 drives to that field point."""
    try:
        robot, _, point = text.partition("=")
        x, y = point.split(",")
        return int(robot), (float(x), float(y))
    except ValueError:
        raise ValueError(f"--goal: expected ID=X_MM,Y_MM, got {text!r}") from None


def parse_field_size(text: str) -> tuple[float, float]:
    """``3000,2000`` -> (3000.0, 2000.0), both positive."""
    try:
        width, height = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected W_MM,H_MM, got {text!r}") from None
    if not (width > 0 and height > 0):
        raise argparse.ArgumentTypeError(f"both sizes must be positive, got {text!r}")
    return width, height


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav planner", description=__doc__.splitlines()[0])
    add_robots_argument(parser, "robot ids to drive (default: 1)")
    parser.add_argument("--navigator", default="hybrid",
                        help="navigator name, or module:function of a plug-in (default: hybrid, A* sub-goals "
                             "followed with the thesis's layers; layered: the thesis's controller with every "
                             "part from the parameters)")
    parser.add_argument("--field-mm", type=parse_field_size, metavar="W,H",
                        help="the field's size (mm, centred on the origin): its edges are walls, goals off it "
                             "are refused (the launcher passes the topology's scene's); without it, the largest "
                             "field centred on the origin inside the camera's view that comes with the poses")
    parser.add_argument("--params", help="controller parameter file (default: the packaged one)")
    parser.add_argument("--goal", action="append", default=[], metavar="ID=X,Y",
                        help="drive robot ID to this field point (mm) instead of the goal vision sees (repeatable)")
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    resolve_mode(args)
    log = setup_logging("planner")
    try:
        params = load_params(args.params)
        navigator = get_navigator(args.navigator)
        goals = dict(parse_goal(g) for g in args.goal)
        for rid, (x, y) in goals.items():
            if (problem := field_goal_problem(args.field_mm, x, y)) is not None:
                raise ValueError(f"--goal {rid}: {problem}")
    except (FieldError, ValueError, LookupError) as exc:
        log.error("%s", exc)
        return 2
    robot_ids = tuple(args.robots)
    states = {rid: new_state() for rid in robot_ids}
    stop = stop_event_on_signals()
    latest: Latest[tuple[int, FieldPoses]] = Latest()   # (arrival wall-clock ns, poses), for the latency split
    # Written by Zenoh's threads, read by the loop: one lock, each value swapped whole.
    lock = threading.Lock()
    settings = PlannerSettings(params, args.navigator, navigator)
    wheel_limit = robot_wheel_limit_mm_s(params)
    halts = HaltState(robot_ids)
    view_field = FieldFromView()    # the field when no --field-mm: inside the camera's view

    def field_now() -> tuple[float, float] | None:
        return args.field_mm or view_field.field_size_mm

    with Bus("planner", BusOptions.from_args(args)) as bus:
        cmd_pubs = {rid: bus.publisher(bus.keys.cmd(rid), express=True) for rid in robot_ids}
        trace_pubs = {rid: bus.publisher(bus.keys.trace(rid)) for rid in robot_ids}
        publish_lock = threading.Lock()   # commands go out from the loop and from the halt handler

        def send_stop(rid: int, stamp_ns: int) -> None:
            with publish_lock:
                pub = cmd_pubs[rid]
                pub.put(stop_command(rid, pub.next_seq(), stamp_ns))

        def on_params(change: ParamsChange):
            nonlocal settings
            with lock:
                settings, answer = answer_change(settings, change.seq, change.values, wheel_limit, time.time_ns())
            if answer.applied:
                log.info("parameters changed: %s", change.values or "nothing")
            else:
                log.warning("refused parameter change %s: %s", change.values, answer.reason)
            return answer

        def on_halt(key: str, request: HaltRequest) -> None:
            with lock:
                newly = halts.apply(request)
                halted = sorted(halts.halted)
            for rid in newly:   # at once, not at the next frame
                send_stop(rid, time.time_ns())
            log.info("%s %s; halted now: %s", "halt" if request.halt else "resume",
                     request.robot_ids or "all", halted or "none")

        def on_goal(key: str, request: GoalRequest) -> None:
            problem = goal_problem(request, bus.keys.robot_id_of(key), robot_ids, field_now())
            if problem is not None:
                bus.drops.drop(key, f"goal refused: {problem}")
                return
            with lock:
                goals[request.robot_id] = (request.x_mm, request.y_mm)
            log.info("robot %d: new goal (%.0f, %.0f) mm", request.robot_id, request.x_mm, request.y_mm)

        def learn_field(field_size_mm: tuple[float, float] | None) -> None:
            """The view gave a new field: say so, and let go of the goals now off it."""
            if field_size_mm is None:
                log.warning("the camera's view does not hold the field's centre: no field edges known")
                return
            log.info("field from the camera's view: %g x %g mm", *field_size_mm)
            with lock:
                for rid, (x, y) in list(goals.items()):
                    if (problem := field_goal_problem(field_size_mm, x, y)) is not None:
                        del goals[rid]
                        bus.drops.drop(bus.keys.goal(rid), f"goal refused: {problem}")

        declare_params_queryable(bus, bus.keys.params(), on_params, lambda: settings.values())
        bus.subscribe(bus.keys.halt(), on_halt)
        for rid in robot_ids:   # only ours: another planner's robots are not our business
            bus.subscribe(bus.keys.goal(rid), on_goal)
        last_poses = time.monotonic()
        stopped_for_timeout = False
        planning = threading.Lock()   # one decision at a time, in whichever thread has the poses first

        def plan_fresh() -> bool:
            """Decides on the newest poses, if any came since the last decision (under ``planning``)."""
            nonlocal last_poses, stopped_for_timeout
            fresh = latest.take_fresh()
            if not fresh:
                return False
            last_poses = time.monotonic()
            stopped_for_timeout = False
            poses_in_ns, poses = next(iter(fresh.values()))
            if args.field_mm is None and view_field.update(poses.view_mm):
                learn_field(view_field.field_size_mm)
            field_size_mm = field_now()
            with lock:
                now = settings
                halted = set(halts.halted)
                frame_goals = dict(goals)
            for rid in robot_ids:
                if rid in halted:
                    send_stop(rid, poses.stamp_ns)
                    continue
                try:
                    age_s = (time.time_ns() - poses.stamp_ns) / 1e9   # capture to now: latency compensation
                    command, trace = plan_robot(now.navigator, now.params, states[rid],
                                                perceive(poses, rid, frame_goals.get(rid), field_size_mm=field_size_mm,
                                                         age_s=age_s),
                                                rid, 0, poses.stamp_ns)
                except Exception as exc:   # e.g. a malformed contour, an overflow: stop rather than guess, go on
                    bus.drops.drop(bus.keys.poses(), f"cannot plan robot {rid}: {exc}")
                    command, trace = stop_command(rid, 0, poses.stamp_ns), None
                with publish_lock:
                    if halts.is_halted(rid):    # halted while planning: the stop already went out
                        continue
                    command.seq = cmd_pubs[rid].next_seq()
                    command.poses_in_ns, command.published_ns = poses_in_ns, time.time_ns()
                    cmd_pubs[rid].put(command)
                if trace is not None:
                    trace.seq = command.seq
                    trace_pubs[rid].put(trace)
            for rid in robot_ids:      # the navigators' work for the next frame, now the commands are out
                try:
                    states[rid].run_deferred()
                except Exception as exc:
                    bus.drops.drop(bus.keys.poses(), f"cannot prepare robot {rid}'s next decision: {exc}")
            return True

        def on_poses(key: str, poses: FieldPoses) -> None:
            latest.put(key, (time.time_ns(), poses))
            # Decided here, in the thread that has the poses: no other thread to wake on the
            # way (docs/latency.md). A decision under way takes these next, in its own thread.
            if PLAN_ON_ARRIVAL and planning.acquire(blocking=False):
                try:
                    plan_fresh()
                finally:
                    planning.release()

        bus.subscribe(bus.keys.poses(), on_poses, max_age_s=POSES_MAX_AGE_S)
        log.info("driving robots %s with navigator %s", list(robot_ids), args.navigator)
        while not stop.is_set():
            latest.updated.wait(WAIT_PERIOD_S)
            with planning:
                planned = plan_fresh()
            if not planned and time.monotonic() - last_poses > POSES_TIMEOUT_S and not stopped_for_timeout:
                log.warning("no poses for %.0f ms: stopping robots", POSES_TIMEOUT_S * 1e3)
                for rid in robot_ids:
                    send_stop(rid, time.time_ns())
                stopped_for_timeout = True
    log.info("stopped")
    return 0
