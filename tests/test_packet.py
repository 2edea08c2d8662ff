"""Radio frame encoder (services/radio/packet.py) against PROTOCOL.md and the C parser."""
from __future__ import annotations

import io
import math
import json
import re
import sys
from pathlib import Path

import pytest

from fieldnav.services.radio import cli as radio_cli
from fieldnav.services.radio.packet import (
    CRC24_INIT, CRC24_POLY, crc24, encode_frame, encode_velocities, frame_bytes, link_budget_rows,
    max_update_hz, to_hex)
from fieldnav.services.robot_emu import feed_cli
from fieldnav.services.robot_emu.firmware import Firmware

PROTOCOL_MD = Path(__file__).resolve().parents[1] / "firmware" / "PROTOCOL.md"


def crc_by_polynomial_division(data: bytes, width: int = 24, poly: int = 0x17B01BD, init: int = 0xFFFFFF) -> int:
    """An MSB-first CRC worked out as the remainder of GF(2) polynomial long division,
    independently of the table-driven code: init * x^(8n) + M(x) * x^width mod G(x)
    (the register starts at init and is shifted 8n times)."""
    dividend = (init << 8 * len(data)) ^ (int.from_bytes(data, "big") << width)
    for bit in range(dividend.bit_length() - 1, width - 1, -1):
        if dividend >> bit & 1:
            dividend ^= poly << (bit - width)
    return dividend


def test_crc_check_value():
    # Koopman's CRC-24/6.2, 0xbd80de in his notation = 0x17b01bd in full.
    assert (1 << 24 | CRC24_POLY) == 0xBD80DE << 1 | 1
    assert CRC24_INIT == 0xFFFFFF
    assert crc24(b"123456789") == crc_by_polynomial_division(b"123456789") == 0x74A079
    for data in (b"", b"\x00", b"\x05\x00\x01\x00\x64\xce", bytes(range(47))):
        assert crc24(data) == crc_by_polynomial_division(data)


def test_single_robot_frame_bytes():
    frame = encode_frame([(1, 100, -50, "drive")], seq=0)
    assert frame[:7] == bytes([0x55] * 4 + [0xFF, 0xFF, 0x01])
    assert frame[7:13] == bytes([5, 0, 1, 0x00, 100, 0xCE])        # LEN, SEQ, ADDR, CTRL, VL, VR
    assert frame[13:] == crc24(frame[7:13]).to_bytes(3, "big")
    assert frame[13:] == bytes([0xA8, 0xEE, 0x65])
    assert len(frame) == frame_bytes(1) == 16


def test_protocol_md_example_matches_encoder():
    text = PROTOCOL_MD.read_text()
    example = re.search(r"```\n(55 55 55 55 [0-9A-F ]+)\n```", text)[1]
    assert example == to_hex(encode_frame([(1, 100, -50, "drive")], seq=0))


def test_units_switch_to_cm_per_s_when_a_wheel_exceeds_127_mm_s():
    assert encode_velocities(127, -127) == (0, 127, -127)
    assert encode_velocities(127.4, 0) == (0, 127, 0)
    assert encode_velocities(127.5, 0) == (0x80, 13, 0)      # rounds to 128 mm/s: cm/s
    assert encode_velocities(300, -24) == (0x80, 30, -2)
    assert encode_velocities(-1270, 1270) == (0x80, -127, 127)  # the link's largest speeds
    for beyond in ((-5000, 0), (0, 1271), (math.nan, 0), (0, math.inf), (1e300, 1e300)):
        with pytest.raises(ValueError):                         # refused, never saturated
            encode_velocities(*beyond)
    assert encode_velocities(-0.5, 0.5) == (0, -1, 1)         # half away from zero


def test_ctrl_byte_modes():
    stop = encode_frame([(2, 0, 0, "stop")], seq=1)
    exit_ = encode_frame([(2, 0, 0, "exit")], seq=1)
    fast = encode_frame([(2, 500, 500, "drive")], seq=1)
    assert stop[10] == 0x01 and exit_[10] == 0x02 and fast[10] == 0x80


def test_seq_wraps_to_low_byte():
    assert encode_frame([(1, 0, 0, "drive")], seq=257)[8] == 1


@pytest.mark.parametrize("commands, message", [
    ([], "1..11 commands"),
    ([(i, 0, 0, "drive") for i in range(12)], "1..11 commands"),
    ([(1, 0, 0, "drive"), (1, 5, 5, "drive")], "unique"),
    ([(256, 0, 0, "drive")], "robot_id"),
    ([(1, 0, 0, "halt")], "ctrl"),
    ([(1, float("nan"), 0, "drive")], "vl_mm_s"),
])
def test_bad_commands_rejected_with_clear_message(commands, message):
    with pytest.raises(ValueError, match=message):
        encode_frame(commands, seq=0)


def test_link_budget_function_matches_protocol_md_table():
    table = {}
    section = PROTOCOL_MD.read_text().split("## Link budget", 1)[1].split("\n## ", 1)[0]
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and cells[0].isdigit():
            table[int(cells[0])] = (int(cells[1]), float(cells[2]), float(cells[3]))
    assert sorted(table) == [1, 3, 5, 11]
    for n, size, air_ms, hz in link_budget_rows():
        assert table[n] == (size, round(air_ms, 1), round(hz, 1))
        assert len(encode_frame([(i, 10, 10, "drive") for i in range(n)], seq=0)) == size
    assert max_update_hz(1) == pytest.approx(60.0)
    assert max_update_hz(11) == pytest.approx(960 / 56)
    assert max_update_hz(1, baud=19200) == pytest.approx(120.0)
    print("\nlink budget at 9600 baud:", [(n, size, round(hz, 1)) for n, size, _, hz in link_budget_rows()])


def test_c_parser_decodes_what_python_encodes():
    commands = [(0, 100, -100, "drive"), (7, 1270, -1270, "drive"), (200, 0, 0, "stop"),
                (255, 13, -13, "exit")]
    accepted = Firmware(7).feed(encode_frame(commands, seq=99))
    assert [(c.id, c.seq, c.vl_mm_s, c.vr_mm_s, c.ctrl) for c in accepted] == [
        (0, 99, 100, -100, "drive"), (7, 99, 1270, -1270, "drive"), (200, 99, 0, 0, "stop"),
        (255, 99, 13, -13, "exit")]


def test_radio_encode_cli_prints_hex(capsys):
    assert radio_cli.main(["encode", "--id", "1", "--vl", "100", "--vr", "-50"]) == 0
    assert capsys.readouterr().out.strip() == "55 55 55 55 FF FF 01 05 00 01 00 64 CE A8 EE 65"
    assert radio_cli.main(["--id", "3", "--vl", "0", "--vr", "0", "--ctrl", "stop", "--seq", "4"]) == 0
    assert capsys.readouterr().out.split()[8:11] == ["04", "03", "01"]


def test_radio_encode_cli_prints_an_exit_as_the_pair_that_ends_the_program(capsys):
    assert radio_cli.main(["encode", "--id", "2", "--vl", "0", "--vr", "0", "--ctrl", "exit", "--seq", "255"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[8] for line in lines] == ["FF", "00"]          # SEQ 255, then 0
    firmware = Firmware(2)
    firmware.feed(bytes.fromhex(lines[0]))
    firmware.tick(0, 0, 0)
    assert firmware.running
    firmware.feed(bytes.fromhex(lines[1]))
    firmware.tick(10, 0, 0)
    assert not firmware.running


def test_radio_encode_cli_rejects_bad_id(capsys):
    assert radio_cli.main(["encode", "--id", "300", "--vl", "0", "--vr", "0"]) == 2
    assert "robot_id" in capsys.readouterr().err


def test_firmware_feed_cli_reads_binary_and_hex(tmp_path, capsys):
    frames = (encode_frame([(1, 50, 60, "drive")], seq=3) + b"\x13\x37"
              + encode_frame([(2, 0, 0, "stop")], seq=4))
    binary = tmp_path / "frames.bin"
    binary.write_bytes(frames)
    hex_text = tmp_path / "frames.hex"
    hex_text.write_text(to_hex(frames) + "\n")
    for path in (binary, hex_text):
        assert feed_cli.main(["feed", str(path)]) == 0
        lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
        assert lines[0] == {"id": 1, "seq": 3, "vl_mm_s": 50, "vr_mm_s": 60, "ctrl": "drive"}
        assert lines[1] == {"id": 2, "seq": 4, "vl_mm_s": 0, "vr_mm_s": 0, "ctrl": "stop"}
        assert lines[2]["frames_ok"] == 2 and lines[2]["bytes_skipped"] == 2
        assert lines[2]["bad_crc"] == 0


def test_firmware_feed_cli_as_one_robot_from_stdin(monkeypatch, capsys):
    frames = encode_frame([(1, 50, 60, "drive")], seq=3) + encode_frame([(2, 5, 5, "drive")], seq=4)
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(frames)))
    assert feed_cli.main(["feed", "--id", "2", "-"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert lines[0]["id"] == 2 and len(lines) == 2
    assert lines[1]["no_entry_for_me"] == 1


def test_firmware_feed_cli_missing_file(tmp_path, capsys):
    assert feed_cli.main(["feed", str(tmp_path / "nope.bin")]) == 2
    assert "nope.bin: cannot read" in capsys.readouterr().err


def test_hamming_distance_of_old_and_new_check_at_frame_lengths():
    """Exhaustive over error patterns that keep the length (fieldnav bench radio): the old
    CRC-16 misses some 4-bit errors; the CRC-24 none below 8 bits in a one-robot frame and
    none below 6 in a five-robot one, as Koopman's table says."""
    from fieldnav.apps.bench_radio import NEW, OLD, hamming_distance, syndromes

    assert hamming_distance(syndromes(OLD, 1), 8) == 4
    assert hamming_distance(syndromes(NEW, 1), 8) == 8
    assert hamming_distance(syndromes(NEW, 5), 6) == 6


def test_false_accept_model_agrees_with_the_c_parser():
    from fieldnav.apps.bench_radio import NEW, OLD, false_accepts

    old = false_accepts(OLD, 1, 4, frames=200_000, seed=3, verify=0)
    assert old["false_accepts"] > 0                        # the incident of issue #10: 4 flips pass CRC-16
    for k in (1, 4, 7):
        new = false_accepts(NEW, 1, k, frames=20_000, seed=3, verify=300)
        assert new["false_accepts"] == 0 and new["c_parser_checked"] == 300 and new["c_parser_disagrees"] == 0


def test_bench_radio_prints_the_tables(capsys):
    from fieldnav.apps.bench import main as bench_main

    assert bench_main(["radio", "--frames", "2000", "--robots", "1", "--max-flips", "2", "--verify", "20",
                       "--hd-robots", "1", "--hd-max-weight", "4"]) == 0
    out = capsys.readouterr().out
    assert "| 1 | 2 | 0 | 0 |" in out and "0 disagreements" in out
