"""`fieldnav firmware feed FILE|-`: run bytes through the firmware's C parser.

Prints each accepted command as one JSON line {"id", "seq", "vl_mm_s", "vr_mm_s",
"ctrl"}, then one JSON line of the parser's error counts. Input is raw bytes, or hex
text such as `fieldnav radio encode` prints (detected automatically).
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from fieldnav.services.robot_emu.firmware import Firmware

# Hex text: pairs of hex digits separated by whitespace, optionally 0x-prefixed or
# written as one run; anything else is taken as raw bytes.
_HEX_TEXT = re.compile(rb"\s*(?:(?:0x)?[0-9a-fA-F]{2}[\s,:]*)+\s*")
# The parser's own address when no robot is named; the counts then ignore no_entry_for_me.
_LISTEN_ALL_ADDR = 0


def decode_input(data: bytes) -> bytes:
    """Raw bytes, or the bytes that hex text spells."""
    if data and _HEX_TEXT.fullmatch(data):
        digits = re.sub(rb"0x|[\s,:]", b"", data)
        if len(digits) % 2 == 0:
            return bytes.fromhex(digits.decode("ascii"))
    return data


def main(argv: list[str]) -> int:
    argv = list(argv)
    if argv and argv[0] == "feed":
        argv = argv[1:]
    parser = argparse.ArgumentParser(
        prog="fieldnav firmware feed",
        description="Feed bytes (raw, or hex text) through the robot firmware's radio parser.")
    parser.add_argument("input", help="file to read, or - for standard input")
    parser.add_argument("--id", type=int, default=None,
                        help="act as robot ID: print only its commands and count frames without it")
    args = parser.parse_args(argv)
    if args.id is not None and not 0 <= args.id <= 255:
        print(f"fieldnav firmware feed: --id must be 0..255, got {args.id}", file=sys.stderr)
        return 2
    try:
        raw = sys.stdin.buffer.read() if args.input == "-" else Path(args.input).read_bytes()
    except OSError as exc:
        print(f"fieldnav firmware feed: {args.input}: cannot read: {exc.strerror}", file=sys.stderr)
        return 2
    firmware = Firmware(args.id if args.id is not None else _LISTEN_ALL_ADDR)
    # The end of the input is an idle line: a frame still open there was cut short.
    for command in firmware.feed(decode_input(raw)) + firmware.idle():
        if args.id is not None and command.id != args.id:
            continue
        print(json.dumps({"id": command.id, "seq": command.seq, "vl_mm_s": command.vl_mm_s,
                          "vr_mm_s": command.vr_mm_s, "ctrl": command.ctrl}))
    counts = firmware.counters()
    if args.id is None:
        for name in ("no_entry_for_me", "commands_ok", "bad_ctrl", "exit_unconfirmed"):
            counts.pop(name)
    counts.pop("feed_overflow")
    print(json.dumps(counts))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
