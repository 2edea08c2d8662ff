"""``fieldnav bench radio``: false accepts of the radio frame check, old against new.

For each frame size (robots per frame) and each number k of flipped bits, N random
frames get k distinct bits flipped at random among the bytes the receiver checks (LEN
up to the end of the check; a flip in the preamble, sync or start byte can only lose a
frame). A frame counts as falsely accepted when the parser's rules pass it: LEN valid
(and, in the old layout, COUNT agreeing with LEN), and the check over the LEN + body
that LEN claims matching the bytes where LEN says the check is - a flipped LEN makes
the parser read into the next frame, which follows every frame here. Two layouts:

- old: LEN SEQ COUNT entries + CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF);
- new: LEN SEQ entries + CRC-24/6.2 (Koopman 0xbd80de; firmware/PROTOCOL.md).

Both expose the same 5 + 4n bytes to the flips. The rules are evaluated with a
table-driven CRC vectorised in numpy (one column of bytes at a time, N frames at once);
for the new layout a sample of the damaged frames also goes through the firmware's C
parser (fieldnav._firmware, as the emulated robot runs it), which must agree. A frame
that the rules reject could still hide an accepted "frame" found by the parser's rescan
(a 0xFF 0x01 inside the body, a valid LEN and a matching check by chance); the model
leaves those out, the C sample would show them.

Second, the Hamming distance of each check at each frame length, exhaustively for
errors that keep the length: the smallest number of bit errors the check misses
(meet in the middle over the per-bit syndromes, up to weight 8).
"""
from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from dataclasses import dataclass

import numpy as np

from fieldnav.services.radio import packet

PREAMBLE_SYNC_START = packet.PREAMBLE + packet.SYNC + bytes((packet.START_BYTE,))
CHUNK_FRAMES = 100_000     # frames per vectorised batch: ~20 MB of bits at 11 robots


@dataclass(frozen=True)
class Layout:
    name: str
    has_count: bool        # a COUNT byte after SEQ that must agree with LEN
    width: int             # check bits
    poly: int
    init: int

    @property
    def check_bytes(self) -> int:
        return self.width // 8

    def header_bytes(self) -> int:
        return 2 if self.has_count else 1

    def body_len(self, n: int) -> int:
        return self.header_bytes() + packet.ENTRY_BYTES * n

    def valid_lengths(self) -> list[int]:
        return [self.body_len(n) for n in range(1, packet.MAX_ROBOTS_PER_FRAME + 1)]


OLD = Layout("old: CRC-16/CCITT-FALSE", True, 16, 0x1021, 0xFFFF)
NEW = Layout("new: CRC-24/6.2", False, packet.CRC24_WIDTH, packet.CRC24_POLY, packet.CRC24_INIT)


def crc_columns(layout: Layout, data: np.ndarray) -> np.ndarray:
    """The layout's CRC of each row of data (uint8, frames x bytes), vectorised over rows."""
    table = np.array(packet.crc_table(layout.width, layout.poly), dtype=np.uint32)
    mask, shift = np.uint32((1 << layout.width) - 1), np.uint32(layout.width - 8)
    crc = np.full(data.shape[0], layout.init, dtype=np.uint32)
    for column in data.T:
        crc = ((crc << np.uint32(8)) & mask) ^ table[((crc >> shift) ^ column) & np.uint32(0xFF)]
    return crc


def encode(layout: Layout, n: int, rng: np.random.Generator, rows: int) -> np.ndarray:
    """rows random frames for n robots, from LEN to the end of the check (uint8)."""
    body_len = layout.body_len(n)
    entries = np.empty((rows, n, 4), dtype=np.uint8)
    entries[:, :, 0] = rng.integers(0, 256, (rows, n))                                  # ADDR
    entries[:, :, 1] = rng.integers(0, 3, (rows, n)) | (rng.integers(0, 2, (rows, n)) << 7)  # CTRL
    entries[:, :, 2:] = rng.integers(-127, 128, (rows, n, 2)).astype(np.int8).view(np.uint8)
    head = [np.full(rows, body_len), rng.integers(0, 256, rows)] + ([np.full(rows, n)] if layout.has_count else [])
    checked = np.concatenate([np.stack(head, axis=1).astype(np.uint8), entries.reshape(rows, 4 * n)], axis=1)
    crc = crc_columns(layout, checked)
    check = np.stack([(crc >> np.uint32(8 * (layout.check_bytes - 1 - i))) & np.uint32(0xFF)
                      for i in range(layout.check_bytes)], axis=1).astype(np.uint8)
    return np.concatenate([checked, check], axis=1)


def on_air(layout: Layout, span: np.ndarray) -> np.ndarray:
    """Whole frames (preamble, sync, start byte, then span) per row."""
    lead = np.frombuffer(PREAMBLE_SYNC_START, dtype=np.uint8)
    return np.concatenate([np.broadcast_to(lead, (span.shape[0], lead.size)), span], axis=1)


def flip_bits(span: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """A copy of span with k distinct random bits flipped in each row."""
    rows, n_bits = span.shape[0], 8 * span.shape[1]
    positions = rng.integers(0, n_bits, (rows, k))
    while k > 1:
        ordered = np.sort(positions, axis=1)
        repeated = (np.diff(ordered, axis=1) == 0).any(axis=1)
        if not repeated.any():
            break
        positions[repeated] = rng.integers(0, n_bits, (int(repeated.sum()), k))
    bits = np.unpackbits(span, axis=1)
    bits[np.arange(rows)[:, None], positions] ^= 1
    return np.packbits(bits, axis=1)


def accepted(layout: Layout, stream: np.ndarray) -> np.ndarray:
    """Which rows of stream (LEN onwards, followed by the next frame) the parser's rules
    accept as a frame starting at column 0."""
    length = stream[:, 0].astype(np.int64)
    ok = np.zeros(stream.shape[0], dtype=bool)
    for body_len in layout.valid_lengths():
        rows = np.flatnonzero(length == body_len)
        if rows.size == 0:
            continue
        if layout.has_count:
            count = (body_len - 2) // packet.ENTRY_BYTES
            rows = rows[stream[rows, 2] == count]
        end = 1 + body_len
        sent = np.zeros(rows.size, dtype=np.uint32)
        for column in range(end, end + layout.check_bytes):
            sent = (sent << np.uint32(8)) | stream[rows, column]
        ok[rows] = crc_columns(layout, stream[rows, :end]) == sent
    return ok


def next_frames(layout: Layout, n: int, rng: np.random.Generator, rows: int, min_bytes: int) -> np.ndarray:
    """Intact frames on the air after each damaged one, at least min_bytes per row."""
    parts, size = [], 0
    while size < min_bytes:
        parts.append(on_air(layout, encode(layout, n, rng, rows)))
        size += parts[-1].shape[1]
    return np.concatenate(parts, axis=1)


def c_parser_false_accepts(frames_on_air: np.ndarray, trailer_frames: int) -> np.ndarray:
    """Per row: frames the firmware's C parser accepted beyond the intact trailer ones."""
    from fieldnav.services.robot_emu.firmware import Firmware

    out = np.zeros(frames_on_air.shape[0], dtype=np.int64)
    for i, row in enumerate(frames_on_air):
        firmware = Firmware(0)
        firmware.feed(row.tobytes())
        firmware.idle()
        out[i] = firmware.counters()["frames_ok"] - trailer_frames
    return out


def false_accepts(layout: Layout, n: int, k: int, frames: int, seed: int, verify: int) -> dict:
    rng = np.random.default_rng([seed, n, k, layout.width])
    span_bytes = 1 + layout.body_len(n) + layout.check_bytes
    longest = 1 + max(layout.valid_lengths()) + layout.check_bytes
    count = disagree = verified = 0
    done = 0
    while done < frames:
        rows = min(CHUNK_FRAMES, frames - done)
        intact = encode(layout, n, rng, rows)
        trailer = next_frames(layout, n, rng, rows, longest - span_bytes)
        if done == 0:
            assert accepted(layout, np.concatenate([intact, trailer], axis=1)).all(), "model rejects intact frames"
        damaged = flip_bits(intact, k, rng)
        hit = accepted(layout, np.concatenate([damaged, trailer], axis=1))
        count += int(hit.sum())
        if layout is NEW and verified < verify:
            sample = np.union1d(np.flatnonzero(hit), np.arange(min(rows, verify - verified)))
            stream = np.concatenate([on_air(layout, damaged[sample]), trailer[sample]], axis=1)
            trailer_frames = trailer.shape[1] // (len(PREAMBLE_SYNC_START) + span_bytes)
            disagree += int((c_parser_false_accepts(stream, trailer_frames) != hit[sample]).sum())
            verified += sample.size
        done += rows
    return {"layout": layout.name, "robots": n, "flipped_bits": k, "frames": frames, "false_accepts": count,
            "per_million": round(count * 1e6 / frames, 2), "c_parser_checked": verified,
            "c_parser_disagrees": disagree}


def syndromes(layout: Layout, n: int) -> np.ndarray:
    """The check's response to each single bit error of an n-robot frame (data bits, then
    check bits): an error pattern passes iff the xor of its bits' syndromes is zero."""
    data_bytes = 1 + layout.body_len(n)
    table = packet.crc_table(layout.width, layout.poly)
    mask = (1 << layout.width) - 1
    out = []
    for bit in range(8 * data_bytes):
        message = bytearray(data_bytes)
        message[bit // 8] = 0x80 >> (bit % 8)
        crc = 0                                    # the linear part: zero init
        for byte in message:
            crc = ((crc << 8) & mask) ^ table[(crc >> (layout.width - 8)) ^ byte]
        out.append(crc)
    out += [1 << (layout.width - 1 - j) for j in range(layout.width)]
    return np.array(out, dtype=np.uint32)


def _xor_sets(s: np.ndarray, weight: int) -> tuple[np.ndarray, np.ndarray]:
    """The xor of every weight-subset of s, with each subset's lowest index (ascending)."""
    values, first = s.copy(), np.arange(len(s))
    for _ in range(weight - 1):
        # Extend every subset by one lower index i: the subsets whose lowest index is above i.
        starts = np.searchsorted(first, np.arange(len(s)), side="right")
        values = np.concatenate([s[i] ^ values[starts[i]:] for i in range(len(s))])
        first = np.concatenate([np.full(len(first) - starts[i], i) for i in range(len(s))])
    return values, first


def hamming_distance(s: np.ndarray, max_weight: int) -> int | None:
    """Smallest number of bit errors with xor zero (missed by the check), or None if
    none up to max_weight. A weight w = a + b with a, b <= 4 is found as a collision of
    an a-set and a b-set; any overlap would be a lighter pattern, found before."""
    sets = {1: s}
    for w in range(2, max_weight + 1):
        a, b = w // 2, w - w // 2
        for m in (a, b):
            if m not in sets:
                sets[m] = _xor_sets(s, m)[0]
        left, right = sets[a], sets[b]
        if a == b:
            ordered = np.sort(left)
            if (np.diff(ordered) == 0).any():
                return w
        elif np.isin(left, right, assume_unique=False).any():
            return w
    return None


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav bench radio", description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1_000_000, help="frames per bit count (default %(default)d)")
    parser.add_argument("--robots", type=int, nargs="+", default=[1, 5], help="robots per frame (default 1 5)")
    parser.add_argument("--max-flips", type=int, default=8, help="flipped bits 1..this (default %(default)d)")
    parser.add_argument("--verify", type=int, default=5000,
                        help="damaged new-layout frames per bit count also run through the C parser")
    parser.add_argument("--hd-robots", type=int, nargs="+", default=[1, 5, 11],
                        help="frame sizes of the exhaustive HD search (default 1 5 11)")
    parser.add_argument("--hd-max-weight", type=int, default=8, help="exhaustive HD search up to this weight")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    bad = [n for n in args.robots + args.hd_robots if not 1 <= n <= packet.MAX_ROBOTS_PER_FRAME]
    if bad or args.frames < 1 or not 1 <= args.max_flips <= 16 or not 2 <= args.hd_max_weight <= 8:
        print("fieldnav bench radio: --robots must be 1..11, --frames >= 1, --max-flips 1..16, "
              "--hd-max-weight 2..8", file=sys.stderr)
        return 2
    assert crc_columns(OLD, np.frombuffer(b"123456789", dtype=np.uint8)[None])[0] == 0x29B1   # its check value
    started = time.perf_counter()
    rows = []
    for n in args.hd_robots:
        for layout in (OLD, NEW):
            # Weight 7 and 8 need every 4-subset: fine for a one-robot frame, GBs for long ones.
            weight_limit = args.hd_max_weight if n == 1 else min(args.hd_max_weight, 6)
            hd = hamming_distance(syndromes(layout, n), weight_limit)
            rows.append({"layout": layout.name, "robots": n, "data_bits": 8 * (1 + layout.body_len(n)),
                         "hamming_distance": hd if hd is not None else f">{weight_limit}"})
    for n, k in itertools.product(args.robots, range(1, args.max_flips + 1)):
        for layout in (OLD, NEW):
            rows.append(false_accepts(layout, n, k, args.frames, args.seed, args.verify))
    seconds = time.perf_counter() - started
    if args.json:
        for row in rows:
            print(json.dumps(row))
        print(json.dumps({"seconds": round(seconds, 1)}))
        return 0
    for row in rows:
        if "hamming_distance" in row:
            print(f"HD {row['layout']:<24} {row['robots']:>2} robots ({row['data_bits']} data bits): "
                  f"{row['hamming_distance']}")
    print(f"\nfalse accepts per 10^6 frames ({args.frames} frames per cell; flips among LEN..check)")
    print("| robots | flipped bits | old CRC-16 | new CRC-24 |")
    print("| --- | --- | --- | --- |")
    by_key = {(r["robots"], r["flipped_bits"], r["layout"]): r for r in rows if "flipped_bits" in r}
    for n, k in itertools.product(args.robots, range(1, args.max_flips + 1)):
        old, new = by_key[(n, k, OLD.name)], by_key[(n, k, NEW.name)]
        print(f"| {n} | {k} | {old['per_million']:g} | {new['per_million']:g} |")
    checked = sum(r["c_parser_checked"] for r in by_key.values())
    disagree = sum(r["c_parser_disagrees"] for r in by_key.values())
    print(f"\nC parser cross-check of the new layout: {checked} damaged frames, {disagree} disagreements; "
          f"{seconds:.0f} s")
    return 1 if disagree else 0
