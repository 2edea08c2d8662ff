"""The console's process list from liveliness tokens (services/console/liveness.py), pure:
alive while a token is present, down once withdrawn, a new pid under the same label is
the same process restarted, the launcher's report adds restarts and processes with no token."""
from __future__ import annotations

from fieldnav.core.bus import alive_key
from fieldnav.core.messages import LauncherStatus, ProcessState
from fieldnav.services.console.liveness import ProcessBoard


def test_a_process_is_alive_while_its_token_is_there_and_down_after():
    board = ProcessBoard("lab", own_key=alive_key("lab", "operator", "console", "pc", 9))
    planner = alive_key("lab", "planner", "planner", "pc", 100)
    board.token(planner, True, now_s=1.0)
    board.token(alive_key("lab", "operator", "console", "pc", 9), True, now_s=1.0)   # the console itself
    board.token("lab/robot/1/cmd", True, now_s=1.0)                                  # not a token
    assert board.snapshot(3.0) == [{"label": "planner", "role": "planner", "host": "pc", "pid": 100, "alive": True,
                                    "for_s": 2.0, "restarts": None, "last_error": ""}]
    board.token(planner, False, now_s=4.0)
    row = board.snapshot(4.5)[0]
    assert row["alive"] is False and row["for_s"] == 0.5 and row["pid"] == 100
    # Restarted: another pid under the same label and host is the same row, alive again.
    board.token(alive_key("lab", "planner", "planner", "pc", 200), True, now_s=6.0)
    row = board.snapshot(6.0)[0]
    assert len(board.snapshot(6.0)) == 1 and row["alive"] and row["pid"] == 200


def test_a_process_with_two_tokens_is_down_only_when_both_are_gone():
    board = ProcessBoard()
    old, new = alive_key("", "vision", "vision:cam0", "pc", 5), alive_key("", "vision", "vision:cam0", "pc", 6)
    board.token(old, True, 0.0)
    board.token(new, True, 0.5)        # a restart whose old session Zenoh has not yet dropped
    board.token(old, False, 1.0)
    assert board.snapshot(1.0)[0]["alive"] is True
    board.token(new, False, 2.0)
    assert board.snapshot(2.0)[0]["alive"] is False


def test_the_launcher_adds_restarts_and_processes_that_never_came_up():
    board = ProcessBoard()
    board.token(alive_key("", "radio", "radio:radio0", "pc", 7), True, 0.0)
    board.launcher(LauncherStatus(seq=1, stamp_ns=1, host="pc", topology="demo", processes=[
        ProcessState(label="radio:radio0", role="radio", host="pc", pid=7, running=True, restarts=2),
        ProcessState(label="camera:cam1", role="camera", host="pc", pid=8, running=False, restarts=5,
                     last_error="--source clip.avi: file not found")]), now_s=1.0)
    rows = {r["label"]: r for r in board.snapshot(2.0)}
    assert rows["radio:radio0"]["alive"] and rows["radio:radio0"]["restarts"] == 2
    assert rows["camera:cam1"]["alive"] is False and "file not found" in rows["camera:cam1"]["last_error"]
