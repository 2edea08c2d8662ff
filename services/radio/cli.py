"""`fieldnav radio encode`: print one radio frame as hex (firmware/PROTOCOL.md); an exit
as the pair of frames the firmware needs (consecutive SEQ), one per line."""
from __future__ import annotations

import argparse
import sys

from fieldnav.services.radio.packet import CTRL_MODES, encode_frame, to_hex


def main(argv: list[str]) -> int:
    argv = list(argv)
    if argv and argv[0] == "encode":
        argv = argv[1:]
    parser = argparse.ArgumentParser(
        prog="fieldnav radio encode",
        description="Print the bytes of one radio frame for one robot, hex, space separated; for "
                    "--ctrl exit the two frames (SEQ, SEQ+1) that the firmware obeys only together.")
    parser.add_argument("--id", type=int, required=True, help="robot address 0..255")
    parser.add_argument("--vl", type=float, required=True, help="left wheel velocity, mm/s")
    parser.add_argument("--vr", type=float, required=True, help="right wheel velocity, mm/s")
    parser.add_argument("--ctrl", choices=sorted(CTRL_MODES), default="drive",
                        help="control mode (default: %(default)s)")
    parser.add_argument("--seq", type=int, default=0, help="frame counter (low 8 bits are sent; default: 0)")
    args = parser.parse_args(argv)
    copies = 2 if args.ctrl == "exit" else 1
    try:
        frames = [encode_frame([(args.id, args.vl, args.vr, args.ctrl)], args.seq + i) for i in range(copies)]
    except ValueError as exc:
        print(f"fieldnav radio encode: {exc}", file=sys.stderr)
        return 2
    for frame in frames:
        print(to_hex(frame))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
