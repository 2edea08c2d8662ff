"""Constants that several components share, pinned to the firmware's C headers (the
source): the ctrl modes, the tick, the failsafe timeout and the frame layout."""
from __future__ import annotations

import re
import typing
from pathlib import Path

from fieldnav._firmware import ffi, lib
from fieldnav.core.messages import Ctrl
from fieldnav.services.radio import packet, scheduler
from fieldnav.services.robot_emu import firmware, robot
from fieldnav.services.robot_emu import service as robot_service
from fieldnav.sim import lockstep

PROTOCOL_MD = (Path(__file__).resolve().parents[1] / "firmware" / "PROTOCOL.md").read_text()
C_MODES = {name.removeprefix("PROTO_").lower(): code
           for name, code in ffi.typeof("enum proto_mode").relements.items()}


def test_ctrl_modes_are_those_of_the_c_enum():
    sent = {name: code for name, code in C_MODES.items() if name != "reserved"}
    assert set(typing.get_args(Ctrl)) == set(sent)
    assert packet.CTRL_MODES == sent
    assert firmware.MODE_NAMES == {code: name for name, code in C_MODES.items()}
    assert max(C_MODES.values()) == lib.PROTO_CTRL_MODE_MASK
    assert not lib.PROTO_CTRL_MODE_MASK & packet.CTRL_CM_PER_S


def test_ctrl_modes_match_protocol_md():
    row = re.search(r"\| 1\.\.0 \| mode: (.*?) \|\n", PROTOCOL_MD)[1]
    documented = {name: int(code) for code, name in re.findall(r"(\d) (\w+)", row)}
    assert documented == C_MODES


def test_each_ctrl_mode_reaches_the_firmware_as_sent():
    for name in typing.get_args(Ctrl):
        accepted = firmware.Firmware(1).feed(packet.encode_frame([(1, 10, -10, name)], seq=0))
        assert [command.ctrl for command in accepted] == [name]


def test_one_tick_everywhere():
    assert lib.FW_TICK_MS == firmware.TICK_MS == 10
    assert robot.TICK_S == lib.FW_TICK_MS / 1000
    assert robot_service.TICK_S == lib.FW_TICK_MS / 1000
    assert lockstep.TICK_NS == lib.FW_TICK_MS * 1_000_000
    assert lockstep.TICK_S == robot.TICK_S
    assert f"whole {lib.FW_TICK_MS} ms tick" in PROTOCOL_MD


def test_failsafe_timeout_is_the_documented_one():
    documented = re.search(r"`FW_CMD_TIMEOUT_MS`, default (\d+) ms", PROTOCOL_MD)
    assert documented and int(documented[1]) == lib.FW_CMD_TIMEOUT_MS
    assert firmware.DEFAULT_CMD_TIMEOUT_MS == lib.FW_CMD_TIMEOUT_MS
    assert firmware.default_config()["cmd_timeout_ms"] == lib.FW_CMD_TIMEOUT_MS
    assert robot.RobotParams().cmd_timeout_ms == lib.FW_CMD_TIMEOUT_MS


def test_idle_line_rule_waits_at_least_one_whole_tick():
    # A byte may arrive just before a tick: only the second tick after it is a whole one.
    assert lib.FW_RX_IDLE_TICKS == 2


def test_frame_layout_of_the_encoder_is_the_parsers():
    assert packet.START_BYTE == lib.PROTO_START_BYTE
    assert set(packet.PREAMBLE) == {lib.PROTO_PREAMBLE_BYTE}
    assert set(packet.SYNC) == {lib.PROTO_SYNC_BYTE}
    assert packet.HEADER_BYTES == lib.PROTO_HEADER_BYTES
    assert packet.ENTRY_BYTES == lib.PROTO_ENTRY_BYTES
    assert packet.MAX_ROBOTS_PER_FRAME == lib.PROTO_MAX_ENTRIES == firmware.MAX_COMMANDS_PER_FRAME
    assert packet.CHECK_BYTES == lib.PROTO_CHECK_BYTES
    assert packet.CRC24_INIT == lib.CRC24_INIT and packet.CRC24_POLY == lib.CRC24_POLY
    assert lib.crc24(b"123456789", 9) == packet.crc24(b"123456789")
    largest = re.search(r"i\.e\. 5, 9, …, (\d+)", PROTOCOL_MD)
    assert int(largest[1]) == lib.PROTO_MAX_BODY_BYTES


def test_exit_confirm_window_is_the_documented_one():
    documented = re.search(r"`FW_EXIT_CONFIRM_MS`, (\d+) ms", PROTOCOL_MD)
    assert documented and int(documented[1]) == lib.FW_EXIT_CONFIRM_MS
    assert scheduler.EXIT_CONFIRM_S == lib.FW_EXIT_CONFIRM_MS / 1000


def test_packed_duties_fit_the_host_tick():
    # fw_host_tick packs each duty as duty + 128 in one byte.
    assert lib.HAL_DUTY_MAX_PCT <= 127
