"""``fieldnav runfolder``: the demo's run folder (motion history, movie, trace CSV, plots,
summary) from any recording.

The messages go through the same RunRecorder and RobotJudge as in ``fieldnav demo``, in
the order they were recorded. Goal and obstacles come from the scene the recording names
(its ``scene`` metadata, which ``fieldnav demo`` writes) or ``--scene``; without one, the
goal vision saw, and no clearance (a real field has no ground truth of its obstacles).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from fieldnav.core.messages import CameraFrame, ControllerTrace, FieldPoses, RobotTruth
from fieldnav.core.outcomes import RobotJudge
from fieldnav.core.scene import SceneError, load_scene
from fieldnav.core.world import clearance_mm
from fieldnav.records.mcapfile import RecordingError, read
from fieldnav.records.views import frame_pixels
from fieldnav.runfolder.recorder import RunRecorder, write_json_atomically

DEFAULT_FPS = 10.0     # when the recording says nothing about its camera rate


def make_run_folder(recording_path: Path, out_dir: Path, scene_path: Path | None = None,
                    robot_id: int | None = None) -> dict:
    recording = read(recording_path)
    meta = recording.metadata
    scene_file = scene_path or (Path(meta["scene"]) if meta.get("scene") else None)
    scene = load_scene(scene_file) if scene_file is not None and scene_file.is_file() else None
    fps = float(meta.get("camera_fps", DEFAULT_FPS))
    messages = [(m, m.decode()) for m in recording.messages]
    truth_ids = sorted({msg.robot_id for _, msg in messages if isinstance(msg, RobotTruth)})
    seen_ids = sorted({r.id for _, msg in messages if isinstance(msg, FieldPoses) for r in msg.robots})
    ids = truth_ids or seen_ids
    if not ids:
        raise RecordingError(f"{recording_path}: no robot in it (neither robot/*/truth nor field/poses)")
    followed = robot_id if robot_id is not None else ids[0]
    goal = scene.goal if scene else next((tuple((msg.goal.x_mm, msg.goal.y_mm)) for _, msg in messages
                                          if isinstance(msg, FieldPoses) and msg.goal is not None), None)
    goal_radius = scene.goal_radius_mm if scene else next(
        (msg.goal.radius_mm for _, msg in messages if isinstance(msg, FieldPoses) and msg.goal is not None), 0.0)
    judges = {rid: RobotJudge(rid, goal or (0.0, 0.0), goal_radius) for rid in ids}
    out_dir.mkdir(parents=True, exist_ok=True)
    recorder = None
    t0_ns = None
    latest_trace = None
    last_pose: dict[int, tuple[float, float, float]] = {}
    frames = 0
    for _m, msg in messages:
        t0_ns = t0_ns or msg.stamp_ns
        t_s = (msg.stamp_ns - t0_ns) / 1e9
        if isinstance(msg, RobotTruth) and msg.robot_id in judges:
            clearance = clearance_mm(scene.obstacles_at(t_s), msg.x_mm, msg.y_mm) if scene else math.inf
            touching = judges[msg.robot_id].update(t_s, msg.x_mm, msg.y_mm, clearance)
            last_pose[msg.robot_id] = (msg.x_mm, msg.y_mm, msg.theta_rad)
            if recorder is not None and msg.robot_id == followed:
                recorder.add_truth(t_s, msg.x_mm, msg.y_mm, msg.theta_rad, msg.vl_mm_s, msg.vr_mm_s,
                                   clearance, touching)
        elif isinstance(msg, FieldPoses) and not truth_ids:
            for robot in msg.robots:     # a real field: vision's poses are all there is
                if robot.id in judges and not robot.missing:
                    judges[robot.id].update(t_s, robot.x_mm, robot.y_mm, math.inf)
                    last_pose[robot.id] = (robot.x_mm, robot.y_mm, robot.theta_rad)
        elif isinstance(msg, ControllerTrace) and msg.robot_id == followed:
            latest_trace = msg
            if recorder is not None:
                recorder.add_trace(t_s, msg)
        elif isinstance(msg, CameraFrame):
            image = np.ascontiguousarray(frame_pixels(msg))
            frames += 1
            if recorder is None:
                recorder = RunRecorder(out_dir, image.copy(), msg.mm_per_px or (scene.camera.mm_per_px if scene else 1.0),
                                       fps, goal_mm=goal, goal_radius_mm=goal_radius)
            recorder.add_frame(image, t_s, last_pose.get(followed), latest_trace)
    per_robot = [j.summary() for j in judges.values()]
    clearances = [r["min_clearance_mm"] for r in per_robot if r["min_clearance_mm"] is not None]
    summary = {
        "recording": str(recording_path),
        "recording_complete": recording.complete,
        "scene": scene.name if scene else None,
        "reached": all(r["reached"] for r in per_robot),
        "time_s": max((r["time_s"] or 0.0 for r in per_robot), default=0.0),
        "path_mm": round(sum(r["path_mm"] for r in per_robot), 1),
        "min_clearance_mm": min(clearances) if clearances else None,
        "collisions": sum(r["collisions"] for r in per_robot),
        "frames": frames,
        "messages": len(messages),
        "robots": per_robot,
    }
    if recorder is not None:
        summary["files"] = {k: str(v) for k, v in recorder.finish(summary).items()}
    else:
        write_json_atomically(out_dir / "summary.json", summary)
    return summary


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav runfolder", description=__doc__.splitlines()[0])
    parser.add_argument("recording", metavar="FILE.mcap")
    parser.add_argument("--out", required=True, metavar="DIR", help="the run folder to write")
    parser.add_argument("--scene", help="scene file for goal and obstacles (default: the recording's)")
    parser.add_argument("--robot", type=int, help="the robot the movie and plots follow (default: the first)")
    args = parser.parse_args(argv)
    try:
        summary = make_run_folder(Path(args.recording), Path(args.out), Path(args.scene) if args.scene else None,
                                  args.robot)
    except (RecordingError, SceneError) as exc:
        print(f"fieldnav runfolder: {exc}", file=sys.stderr)
        return 2
    print(f"runfolder: {args.out}: {summary['messages']} messages, {summary['frames']} frames, "
          f"reached {summary['reached']}, collisions {summary['collisions']}", file=sys.stderr)
    return 0
