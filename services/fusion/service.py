"""``fieldnav fusion``: every camera's ``field/poses/<cam>`` in, one ``field/poses`` out.

Each vision process of a topology with several cameras publishes what its camera saw
in the field frame; this service merges them (merge.py: latency compensated to the
newest capture, overlaps averaged by confidence and distance from each image's edge,
ids kept across the seams, obstacles united) and publishes the result once per camera
message, stamped with the newest capture time. Only a camera's newest message
matters: one that arrives while another is merged replaces any waiting one.
"""
from __future__ import annotations

import argparse
import time

from fieldnav.core.bus import Bus, BusOptions, Latest, add_bus_arguments, resolve_mode
from fieldnav.core.lifecycle import add_robots_argument, setup_logging, stop_event_on_signals
from fieldnav.core.messages import FieldPoses
from fieldnav.services.fusion.merge import FusionParams, PoseFusion
from fieldnav.services.vision.service import start_pose

POSES_MAX_AGE_S = 0.5   # older camera poses are dropped on arrival: their robots have moved on
WAIT_PERIOD_S = 0.1     # how often the loop looks at the stop request when nothing comes


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav fusion", description=__doc__.splitlines()[0])
    add_robots_argument(parser, "robot ids to report (default: 1)")
    parser.add_argument("--start", action="append", default=[], type=start_pose, metavar="ID=X,Y,THETA_DEG",
                        help="where a robot starts (mm, degrees): binds its id to the first sighting; repeatable")
    d = FusionParams()
    parser.add_argument("--edge-margin-mm", type=float, default=d.edge_margin_mm,
                        help="a camera gives no weight to a robot this close to its image edge (default: %(default)s)")
    parser.add_argument("--blend-mm", type=float, default=d.blend_mm,
                        help="beyond the margin, the distance over which its weight rises to full (default: %(default)s)")
    add_bus_arguments(parser)
    args = parser.parse_args(argv)
    resolve_mode(args)
    log = setup_logging("fusion")
    if args.blend_mm <= 0 or args.edge_margin_mm < 0:
        log.error("--blend-mm must be > 0 and --edge-margin-mm >= 0")
        return 2
    unknown = [rid for rid, *_ in args.start if rid not in args.robots]
    if unknown:
        log.error("--start: robot %d is not reported (--robots %s)", unknown[0], ",".join(map(str, args.robots)))
        return 2
    fusion = PoseFusion(list(args.robots), FusionParams(edge_margin_mm=args.edge_margin_mm, blend_mm=args.blend_mm))
    starts = args.start   # seeded at the first message, with its stamp
    stop = stop_event_on_signals()
    incoming: Latest[FieldPoses] = Latest()
    with Bus("fusion", BusOptions.from_args(args)) as bus:
        bus.subscribe(bus.keys.cam_poses("*"), incoming.put, max_age_s=POSES_MAX_AGE_S)
        fused = bus.publisher(bus.keys.poses())
        log.info("merging %s into %s for robots %s", bus.keys.cam_poses("*"), fused.key, args.robots)
        while not stop.is_set():
            if not incoming.updated.wait(WAIT_PERIOD_S):
                continue
            for key, poses in sorted(incoming.take_fresh().items(), key=lambda item: item[1].stamp_ns):
                for rid, x_mm, y_mm, theta_rad in starts:
                    fusion.seed(rid, x_mm, y_mm, theta_rad, stamp_ns=poses.stamp_ns)
                starts = []
                poses.cam = key.rsplit("/", 1)[-1]   # the key names the camera, whatever the sender wrote
                try:
                    result = fusion.update(poses, fused.next_seq())
                except Exception as exc:   # a bug on one message: counted, the next one is merged
                    bus.drops.failed(key, exc)
                    continue
                result.published_ns = time.time_ns()
                fused.put(result)
    log.info("stopped after %d fused poses (%d sightings without a free id)", fused.seq, fusion.unassigned)
    return 0
