"""Fuzzing the firmware parser's rescan path (PROTOCOL.md, "Parser and resynchronisation").

Random corruption (tests/test_firmware_fuzz.py) mostly leaves LEN invalid, so the
parser rejects the frame at LEN, long before the frame's claimed end: a parser that
skipped the claimed length after a bad check would pass it. Here the damage keeps LEN
valid, so frames get as far as the check (CRC-24):

- flips in SEQ, the entries and the check only: each damaged frame is rejected by its
  check (up to 4 flips always: the CRC-24 has HD >= 6 at these lengths);
- a frame whose LEN claims more entries than it has (or a fake header in
  garbage before a frame): its claimed length swallows the start of the next, intact
  frame, which only a rescan from the byte after the rejected start byte can find.

The firmware's counters (fw_get_counters) show which path each example took.
"""
from __future__ import annotations

from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from fieldnav.services.radio.packet import CHECK_BYTES, crc24, encode_frame
from fieldnav.services.robot_emu.firmware import Firmware
from helpers import decoded, radio_commands

LEN_AT, SEQ_AT, ENTRIES_AT = 7, 8, 9   # 0..6: preamble, sync, start byte
HEADER = b"\x55\x55\x55\x55\xff\xff\x01"
MAX_ENTRIES = 11
FUZZ = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])

frames = st.lists(st.tuples(radio_commands(MAX_ENTRIES), st.integers(0, 255)), min_size=1, max_size=5)


def accepted_tuples(firmware: Firmware, data: bytes):
    """Commands accepted from data, the line going quiet after it."""
    return [(c.id, c.seq, c.vl_mm_s, c.vr_mm_s, c.ctrl) for c in firmware.feed(data) + firmware.idle()]


def crc_matches(stream: bytes, start: int) -> bool | None:
    """Whether the frame whose start byte is stream[start] passes its check (None: it runs past the end)."""
    length = stream[start + 1]
    end = start + 2 + length + CHECK_BYTES
    if end > len(stream):
        return None
    return crc24(stream[start + 1:end - CHECK_BYTES]) == int.from_bytes(stream[end - CHECK_BYTES:end], "big")


@FUZZ
@given(frames, st.data())
def test_payload_and_crc_flips_are_rejected_by_the_crc(frame_list, data):
    firmware = Firmware(1)
    stream, expected, damaged = b"", [], 0
    for cmds, seq in frame_list:
        frame = bytearray(encode_frame(cmds, seq))
        if data.draw(st.booleans(), label="damage this frame"):
            positions = [SEQ_AT] + list(range(ENTRIES_AT, len(frame)))      # not LEN
            for position in data.draw(st.lists(st.sampled_from(positions), min_size=1, max_size=4, unique=True),
                                      label="positions"):
                frame[position] ^= 1 << data.draw(st.integers(0, 7), label="bit")
            assert not crc_matches(bytes(frame), HEADER.index(1))        # HD >= 6: up to 5 flips always caught
            damaged += 1
        else:
            expected += decoded(cmds, seq)
        stream += bytes(frame)
    assert accepted_tuples(firmware, stream) == expected
    counts = firmware.counters()
    # Each damaged frame reached its check (the rescan of its bytes may find and reject more:
    # a SEQ of 0xFF before an ADDR of 1 looks like a start).
    assert counts["bad_crc"] >= damaged
    assert counts["frames_ok"] == len(frame_list) - damaged


@st.composite
def lying_frames(draw):
    """A frame whose valid LEN claims at least two entries more than it carries:
    either a real frame re-headed (over-claimed) or a fake header in garbage (filler bytes)."""
    if draw(st.booleans()):   # over-claimed real frame, else a fake header in filler
        cmds = draw(radio_commands(MAX_ENTRIES - 2))
        body = encode_frame(cmds, draw(st.integers(0, 255)))[SEQ_AT:]   # SEQ .. check
        claimed = draw(st.integers(len(cmds) + 2, MAX_ENTRIES))
    else:
        claimed = draw(st.integers(2, MAX_ENTRIES))
        body = bytes([draw(st.integers(0, 255))])
        # Short enough that the claim reaches past the next frame's start byte.
        body += draw(st.binary(max_size=4 * claimed - 4).filter(lambda b: 0xFF not in b))
    return HEADER + bytes([1 + 4 * claimed]) + body


@FUZZ
@given(lying_frames(), st.lists(st.tuples(radio_commands(MAX_ENTRIES), st.integers(0, 255)), min_size=1, max_size=3))
def test_a_frame_swallowed_by_a_rejected_claim_is_found_by_the_rescan(lie, frame_list):
    stream = lie + b"".join(encode_frame(c, s) for c, s in frame_list)
    start = len(HEADER) - 1
    claimed_end = start + 2 + stream[LEN_AT] + CHECK_BYTES        # one past the lie's claimed check
    next_start = len(lie) + len(HEADER) - 1
    assert claimed_end > next_start       # skipping the claimed length would lose the next frame
    verdict = crc_matches(stream, start)
    assume(verdict is not True)
    firmware = Firmware(1)
    assert accepted_tuples(firmware, stream) == [e for c, s in frame_list for e in decoded(c, s)]
    counts = firmware.counters()
    # Rejected by its check (or, if the claim runs past the end, as truncated when the line went quiet) ...
    assert counts["bad_crc" if verdict is False else "truncated"] >= 1
    # ... and every intact frame after it still accepted.
    assert counts["frames_ok"] == len(frame_list)


def test_an_over_claimed_frame_costs_only_itself():
    """One frame, damaged in LEN (1 entry claims 3), before an intact one."""
    lie = bytearray(encode_frame([(1, 10, 10, "drive")], seq=1))
    lie[LEN_AT] = 1 + 4 * 3
    intact = encode_frame([(1, 50, -50, "drive")], seq=2)
    firmware = Firmware(1)
    assert accepted_tuples(firmware, bytes(lie) + intact) == [(1, 2, 50, -50, "drive")]
    counts = firmware.counters()
    assert (counts["bad_crc"], counts["frames_ok"], counts["bad_length"]) == (1, 1, 0)
