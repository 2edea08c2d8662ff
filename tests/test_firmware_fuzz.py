"""Fuzzing the firmware's C parser through the binding (hypothesis).

What must hold, whatever arrives on the air:
- the parser never accepts a frame whose bytes were changed (the accepted commands
  are always exactly what some intact frame encoded);
- every intact frame is accepted, whatever garbage, corrupted or truncated frames
  came before it (resynchronisation by rescanning, PROTOCOL.md).
"""
from __future__ import annotations

from collections import Counter

from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from fieldnav.services.radio.packet import encode_frame
from fieldnav.services.robot_emu.firmware import Firmware
from fieldnav.services.robot_emu.noisy_link import NoisyLink
from helpers import decoded, radio_commands

FIGURES: Counter = Counter()
PAYLOAD_START = 7          # LEN is the first byte the check covers; 0..6 are preamble, sync, start
FUZZ = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])

commands = radio_commands()
frames = st.lists(st.tuples(commands, st.integers(0, 255)), min_size=1, max_size=6)


def accepted_tuples(firmware: Firmware, data: bytes, then_idle: bool = True):
    """Commands accepted from data; then_idle: the line goes quiet after it."""
    accepted = firmware.feed(data) + (firmware.idle() if then_idle else [])
    return [(c.id, c.seq, c.vl_mm_s, c.vr_mm_s, c.ctrl) for c in accepted]


def record(firmware: Firmware, tried: int) -> None:
    counts = firmware.counters()
    FIGURES["frames tried"] += tried
    for name in ("frames_ok", "bad_crc", "bad_length", "truncated", "bytes_skipped"):
        FIGURES[name] += counts[name]


@FUZZ
@given(st.binary(max_size=600))
def test_random_garbage_never_accepted_and_never_crashes(garbage):
    firmware = Firmware(1)
    assert accepted_tuples(firmware, garbage) == []
    record(firmware, 0)
    FIGURES["garbage bytes"] += len(garbage)


@FUZZ
@given(st.binary(max_size=200), frames)
def test_intact_frames_after_garbage_all_accepted(garbage, frame_list):
    firmware = Firmware(1)
    data = garbage + b"".join(encode_frame(c, s) for c, s in frame_list)
    expected = [entry for c, s in frame_list for entry in decoded(c, s)]
    assert accepted_tuples(firmware, data) == expected
    record(firmware, len(frame_list))


@FUZZ
@given(frames, st.data())
def test_corrupted_frames_rejected_intact_ones_kept(frame_list, data):
    firmware = Firmware(1)
    stream, expected = b"", []
    corrupted = 0
    for cmds, seq in frame_list:
        frame = bytearray(encode_frame(cmds, seq))
        if data.draw(st.booleans(), label="corrupt this frame"):
            # Distinct bytes, each changed: two flips of one byte could cancel and leave the frame intact.
            positions = data.draw(st.sets(st.integers(PAYLOAD_START, len(frame) - 1), min_size=1, max_size=3),
                                  label="bytes hit")
            for position in positions:
                frame[position] ^= data.draw(st.integers(1, 255), label="xor")
            corrupted += 1
        else:
            expected += decoded(cmds, seq)
        stream += bytes(frame)
    assert accepted_tuples(firmware, stream) == expected
    record(firmware, len(frame_list))
    FIGURES["frames corrupted"] += corrupted


@FUZZ
@given(frames, st.data())
def test_truncated_and_concatenated_frames(frame_list, data):
    firmware = Firmware(1)
    pieces, cut_off, expected = [], [], []
    for cmds, seq in frame_list:
        frame = encode_frame(cmds, seq)
        if data.draw(st.booleans(), label="truncate this frame"):
            keep = data.draw(st.integers(0, len(frame) - 1), label="keep")
            frame, lost = frame[:keep], frame[keep:]
            FIGURES["frames truncated"] += 1
        else:
            lost = b""
            expected += decoded(cmds, seq)
        pieces.append(frame)
        cut_off.append(lost)
    for i, lost in enumerate(cut_off):
        # A frame cut short of bytes that the next frame happens to begin with (its last CRC
        # byte equal to a preamble byte) is whole again in the stream: not a truncation.
        assume(not lost or not b"".join(pieces[i + 1:]).startswith(lost))
    stream = b"".join(pieces)
    # Byte by byte and in one piece must agree.
    assert accepted_tuples(firmware, stream) == expected
    one_by_one = Firmware(1)
    byte_by_byte = [t for i in range(len(stream))
                    for t in accepted_tuples(one_by_one, stream[i:i + 1], then_idle=False)]
    assert byte_by_byte + accepted_tuples(one_by_one, b"") == expected
    record(firmware, len(frame_list))


def test_noisy_link_stream_never_accepts_a_changed_frame():
    """2000 frames over a link with bit errors, drops and truncations (deterministic seed)."""
    link = NoisyLink(bit_flip_rate=2e-3, drop_rate=2e-3, truncate_rate=0.02, seed=7)
    firmware = Firmware(1)
    sent = {}
    received = []
    for k in range(2000):
        cmds = [(1, (k * 37) % 255 - 127, (k * 91) % 255 - 127, "drive"), (2 + k % 50, k % 100, 0, "stop")]
        seq = k % 256
        sent.setdefault(seq, []).append(tuple(decoded(cmds, seq)))
        received += accepted_tuples(firmware, link.apply(encode_frame(cmds, seq)))
    frames_got = [tuple(received[i:i + 2]) for i in range(0, len(received), 2)]
    assert len(received) % 2 == 0
    for frame in frames_got:
        assert frame in sent[frame[0][1]]
    counts = firmware.counters()
    assert counts["frames_ok"] == len(frames_got)
    assert len(frames_got) > 1400
    print(f"\nnoisy link: 2000 frames sent, {len(frames_got)} accepted, bits flipped {link.bits_flipped}, "
          f"bytes dropped {link.bytes_dropped}, truncations {link.truncations}, counters {counts}")


def test_zz_print_fuzz_figures():
    print("\nfuzz figures:", dict(FIGURES))
    assert FIGURES["frames tried"] > 0
