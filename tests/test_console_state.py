"""The cameras' and radios' state the console shows, pure (services/console/core.py):
the console polls every service while an operator's change is under way, so a poll's
answer given before the change can arrive after the change's own answer."""
from __future__ import annotations

from fieldnav.core.messages import ParamsAnswer
from fieldnav.services.console.core import newest_state


def _camera_answer(stamp_ns: int, running: bool) -> ParamsAnswer:
    return ParamsAnswer(seq=1, stamp_ns=stamp_ns, service="field-emu:cam0", applied=True,
                        values={"cam": "cam0", "running": running, "source": "emulated"})


def test_a_poll_answered_before_a_stop_does_not_undo_the_stop():
    state = newest_state(None, _camera_answer(100, running=True), now=1.0)
    state = newest_state(state, _camera_answer(300, running=False), now=1.2)    # Stop camera's answer
    state = newest_state(state, _camera_answer(200, running=True), now=1.3)     # the poll's, given before it
    assert state.values["running"] is False
    assert state.heard_at == 1.3 and state.stamp_ns == 300     # still heard from: the service is there


def test_the_next_poll_after_a_stop_is_taken():
    state = newest_state(None, _camera_answer(300, running=False), now=1.0)
    state = newest_state(state, _camera_answer(400, running=True), now=2.0)     # started from elsewhere
    assert state.values == {"cam": "cam0", "running": True, "source": "emulated", "service": "field-emu:cam0"}
