"""``fieldnav planner``: ``field/poses`` in, ``robot/<id>/cmd`` (and its trace) out.

A thin shell around the navigator: it builds each robot's perception from the
newest poses, calls the navigator with the frame's time as the clock, and carries
the frame's ``stamp_ns`` onto the command. A robot that vision lost, or poses that
stop coming, get a stop command. Parameters can be changed live by publishing a
``ParamsChange`` on ``params/planner`` (the thesis's control dialog), e.g.
with ``fieldnav planner set obstacle_model=circles``; a ``navigator`` entry switches
the navigator itself.
"""
from __future__ import annotations

import argparse
import time

from fieldnav.core.bus import Bus, BusOptions, Latest, add_bus_arguments, resolve_mode
from fieldnav.core.lifecycle import add_robots_argument, setup_logging, stop_event_on_signals
from fieldnav.core.messages import FieldPoses, ParamsChange
from fieldnav.services.planner.params import load_params
from fieldnav.services.planner.planning import perceive, plan_robot, stop_command
from fieldnav.services.planner.registry import get_navigator, new_state
from fieldnav.core.tomlfields import FieldError

POSES_MAX_AGE_S = 0.5     # poses older than this are stale on arrival and dropped
POSES_TIMEOUT_S = 0.3     # no poses for this long: command the robots to stop
WAIT_PERIOD_S = 0.05


def parse_goal(text: str) -> tuple[int, tuple[float, float]]:
    """``2=650,-300`` -> (2, (650.0, -300.0)): robot 2 drives to that field point."""
    try:
        robot, _, point = text.partition("=")
        x, y = point.split(",")
        return int(robot), (float(x), float(y))
    except ValueError:
        raise ValueError(f"--goal: expected ID=X_MM,Y_MM, got {text!r}") from None


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav planner", description=__doc__.splitlines()[0])
    add_robots_argument(parser, "robot ids to drive (default: 1)")
    parser.add_argument("--navigator", default="layered",
                        help="navigator name, or module:function of a plug-in (default: layered, "
                             "the thesis's controller with every part chosen by the parameters)")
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
    except (FieldError, ValueError, LookupError) as exc:
        log.error("%s", exc)
        return 2
    robot_ids = args.robots
    states = {rid: new_state() for rid in robot_ids}
    stop = stop_event_on_signals()
    latest: Latest[FieldPoses] = Latest()
    overrides: Latest[dict] = Latest()
    with Bus("planner", BusOptions.from_args(args)) as bus:
        bus.subscribe(bus.keys.poses(), latest.put, max_age_s=POSES_MAX_AGE_S)

        def on_params(key: str, change: ParamsChange) -> None:
            overrides.put(key, change.values)
            latest.updated.set()

        bus.subscribe(bus.keys.params(), on_params)
        cmd_pubs = {rid: bus.publisher(bus.keys.cmd(rid), express=True) for rid in robot_ids}
        trace_pubs = {rid: bus.publisher(bus.keys.trace(rid)) for rid in robot_ids}
        log.info("driving robots %s with navigator %s", robot_ids, args.navigator)
        last_poses = time.monotonic()
        stopped_for_timeout = False
        while not stop.is_set():
            latest.updated.wait(WAIT_PERIOD_S)
            for change in overrides.take_fresh().values():
                try:
                    change = dict(change)
                    new_navigator = get_navigator(change.pop("navigator")) if "navigator" in change else navigator
                    params = params.replace(**change) if change else params
                    navigator = new_navigator
                    log.info("parameters changed: %s", change or "navigator only")
                except (ValueError, TypeError, LookupError) as exc:
                    log.warning("rejected parameter change %s: %s", change, exc)
            fresh = latest.take_fresh()
            if not fresh:
                if time.monotonic() - last_poses > POSES_TIMEOUT_S and not stopped_for_timeout:
                    log.warning("no poses for %.0f ms: stopping robots", POSES_TIMEOUT_S * 1e3)
                    for rid in robot_ids:
                        pub = cmd_pubs[rid]
                        pub.put(stop_command(rid, pub.next_seq(), time.time_ns()))
                    stopped_for_timeout = True
                continue
            last_poses = time.monotonic()
            stopped_for_timeout = False
            poses = next(iter(fresh.values()))
            for rid in robot_ids:
                seq = cmd_pubs[rid].next_seq()
                try:
                    command, trace = plan_robot(navigator, params, states[rid], perceive(poses, rid, goals.get(rid)),
                                                rid, seq, poses.stamp_ns)
                except Exception as exc:   # e.g. a malformed contour, an overflow: stop rather than guess, go on
                    bus.drops.drop(bus.keys.poses(), f"cannot plan robot {rid}: {exc}")
                    command, trace = stop_command(rid, seq, poses.stamp_ns), None
                cmd_pubs[rid].put(command)
                if trace is not None:
                    trace_pubs[rid].put(trace)
    log.info("stopped")
    return 0
