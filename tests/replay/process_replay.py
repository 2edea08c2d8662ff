"""Process replay (openpilot's selfdrive/test/process_replay): recorded poses through the
planner's pure step and the radio's scheduler and encoder, compared with pinned references.

Each case is three files here: ``NAME.mcap`` (``field/poses``, ``robot/*/cmd`` and
``radio/*/tx`` of a real ``fieldnav demo`` run), ``NAME.case.json`` (navigator, robots,
goals, links, the field's size: what the demo's planner and radio were started with) and ``NAME.ref.json``
(the commands and radio bytes this code made from those poses when the references were
last updated). The clock is simulated from the stamps: each poses message is planned at
its own stamp, and the radio is ticked every ``TICK_NS`` until the next one, so a run is
deterministic and independent of the machine's speed.

Update the references after a deliberate change: ``python -m tests.replay.update``.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from fieldnav.core.messages import FieldPoses
from fieldnav.records.mcapfile import read
from fieldnav.services.planner.field_walls import FieldFromView
from fieldnav.services.planner.params import load_params
from fieldnav.services.planner.planning import perceive, plan_robot, stop_command
from fieldnav.services.planner.registry import get_navigator, new_state
from fieldnav.services.radio.scheduler import LinkScheduler

HERE = Path(__file__).resolve().parent
TICK_NS = 5_000_000          # the radio's simulated polling period (its service sleeps up to 10 ms)
DECIMALS = 6                 # wheel speeds compared to a micrometre per second
SHOW_DIFFERENCES = 8         # the failure message lists this many differing messages


def cases() -> list[str]:
    return sorted(p.name[: -len(".case.json")] for p in HERE.glob("*.case.json"))


@dataclass
class Case:
    name: str
    navigator: str
    robots: list[int]
    goals: dict[int, tuple[float, float]]
    links: dict[str, list[int]]
    baud: int = 9600
    max_hz: float = 50.0
    field_mm: tuple[float, float] | None = None    # the planner's --field-mm (else the poses' view's): walls

    @classmethod
    def load(cls, name: str, folder: Path = HERE) -> "Case":
        data = json.loads((folder / f"{name}.case.json").read_text())
        return cls(name, data["navigator"], list(data["robots"]),
                   {int(k): tuple(v) for k, v in data.get("goals", {}).items()},
                   {k: list(v) for k, v in data["links"].items()}, data.get("baud", 9600), data.get("max_hz", 50.0),
                   tuple(data["field_mm"]) if "field_mm" in data else None)


def run_case(case: Case, params=None, folder: Path = HERE) -> dict:
    """Commands and radio frames made from the case's recorded poses (params: the controller's)."""
    params = params if params is not None else load_params()
    navigator = get_navigator(case.navigator)
    poses = [m.decode() for m in read(folder / f"{case.name}.mcap", ["poses"]).messages]
    poses = [p for p in poses if isinstance(p, FieldPoses) and p.valid]
    states = {rid: new_state() for rid in case.robots}
    seqs = {rid: 0 for rid in case.robots}
    links = {name: LinkScheduler(ids, baud=case.baud, max_hz=case.max_hz) for name, ids in case.links.items()}
    commands, frames = [], []
    t0 = poses[0].stamp_ns if poses else 0
    view_field = FieldFromView()
    for i, message in enumerate(poses):
        now_ns = message.stamp_ns
        view_field.update(message.view_mm)
        field_mm = case.field_mm or view_field.field_size_mm
        for rid in case.robots:
            seqs[rid] += 1
            try:
                perception = perceive(message, rid, case.goals.get(rid), field_size_mm=field_mm)
                command, _trace = plan_robot(navigator, params, states[rid], perception, rid, seqs[rid], now_ns)
            except ValueError:      # the service stops a robot it cannot plan for; so does the replay
                command = stop_command(rid, seqs[rid], now_ns)
            commands.append({"robot": rid, "seq": command.seq, "t_ns": now_ns - t0,
                             "vl_mm_s": round(command.vl_mm_s, DECIMALS), "vr_mm_s": round(command.vr_mm_s, DECIMALS),
                             "ctrl": command.ctrl})
            for scheduler in links.values():
                scheduler.offer(command, now_ns / 1e9)
        end_ns = poses[i + 1].stamp_ns if i + 1 < len(poses) else now_ns + 100_000_000
        tick = now_ns
        while tick < end_ns:
            for name, scheduler in links.items():
                frame = scheduler.next_frame(tick / 1e9, tick)
                if frame is not None:
                    scheduler.sent(frame, tick / 1e9)
                    frames.append({"link": name, "t_ns": tick - t0, "hex": frame.data.hex()})
            tick += TICK_NS
    return {"case": case.name, "poses": len(poses), "commands": commands, "frames": frames}


def reference_path(name: str, folder: Path = HERE) -> Path:
    return folder / f"{name}.ref.json"


def write_reference(result: dict, folder: Path = HERE) -> Path:
    path = reference_path(result["case"], folder)
    path.write_text(json.dumps(result, indent=0, sort_keys=True) + "\n")
    return path


def differences(reference: dict, result: dict) -> list[str]:
    """What moved, message by message: empty when the replay matches the reference."""
    out = []
    for kind in ("commands", "frames"):
        ref, new = reference[kind], result[kind]
        moved = [(i, a, b) for i, (a, b) in enumerate(zip(ref, new)) if a != b]
        if len(ref) != len(new):
            out.append(f"{kind}: {len(ref)} in the reference, {len(new)} now")
        if moved:
            out.append(f"{kind}: {len(moved)} of {min(len(ref), len(new))} differ; first:")
            for i, a, b in moved[:SHOW_DIFFERENCES]:
                changed = {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}
                where = f"robot {a.get('robot')}" if kind == "commands" else f"link {a.get('link')}"
                out.append(f"  #{i} ({where}, t={a.get('t_ns', 0) / 1e9:.3f} s): "
                           + ", ".join(f"{k} {x!r} -> {y!r}" for k, (x, y) in changed.items()))
    return out


def compare(name: str, params=None, folder: Path = HERE) -> list[str]:
    reference = json.loads(reference_path(name, folder).read_text())
    return differences(reference, run_case(Case.load(name, folder), params, folder))
