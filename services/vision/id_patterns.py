"""Id patterns: which robot is which, from four dots around the rear/front pair.

After the RoboCup Small Size League's standard pattern (ssl-vision): a centre marker
gives position, coloured dots around it in two colours give the id. Here the
rear (green) → front (blue) pair already gives the heading, so the dots sit at four
fixed places in the robot's own frame, and a robot that turns reads the same:

    slot 0: front left   (+forward_mm, +side_mm)
    slot 1: front right  (+forward_mm, -side_mm)
    slot 2: rear left    (-forward_mm, +side_mm)
    slot 3: rear right   (-forward_mm, -side_mm)

(forward along the heading, side to its left, in mm from the robot's centre.) Every
slot always holds a dot, of colour 0 or colour 1; pattern p (1 … 16) has colour
``(p - 1) >> k & 1`` in slot k. Since all four dots are always there, a dot that is
not seen (hidden, cut by the image edge, washed out) leaves a slot empty and the
pattern unread, rather than reading as another robot's: that robot is then named
by the tracker's association alone (tracker.py), as without patterns.

``robots[p - 1]`` wears pattern p (vision config ``[id_pattern] robots``); the
emulated camera paints the same dots (field_emu/render.py).
"""
from __future__ import annotations

from dataclasses import dataclass

SLOT_SIGNS = ((+1, +1), (+1, -1), (-1, +1), (-1, -1))   # (forward, left) sign of slots 0-3
MAX_PATTERNS = 1 << len(SLOT_SIGNS)                       # 16: two colours in four slots
PATTERN_CLASSES = ("pattern_0", "pattern_1")             # the colour classes of the two dot colours


@dataclass(frozen=True)
class IdPatterns:
    """Who wears which pattern, and where the dots are on the top plate."""

    robots: tuple[int, ...]             # robots[p - 1] wears pattern p
    forward_mm: float = 35.0            # dot centres ahead of / behind the robot's centre
    side_mm: float = 55.0               # ... and to its left / right
    radius_mm: float = 20.0             # every dot
    bgr: tuple[tuple[int, int, int], tuple[int, int, int]] = ((200, 40, 200), (30, 220, 230))  # colour 0, 1

    def pattern_of(self, robot_id: int | None) -> int | None:
        """The pattern (1 … 16) the robot wears, None for a robot wearing none."""
        for k, rid in enumerate(self.robots):
            if rid == robot_id:
                return k + 1
        return None

    def robot_of(self, pattern: int) -> int | None:
        return self.robots[pattern - 1] if 1 <= pattern <= len(self.robots) else None

    def dots(self, pattern: int) -> list[tuple[float, float, int]]:
        """(forward_mm, left_mm, colour) of each of the pattern's dots, slot by slot."""
        code = pattern - 1
        return [(sf * self.forward_mm, sl * self.side_mm, (code >> k) & 1) for k, (sf, sl) in enumerate(SLOT_SIGNS)]

    def dots_of(self, robot_id: int | None) -> list[tuple[float, float, tuple[int, int, int]]]:
        """(forward_mm, left_mm, bgr) of the dots the robot wears (none if it wears no pattern)."""
        pattern = self.pattern_of(robot_id)
        if pattern is None:
            return []
        return [(f, s, self.bgr[colour]) for f, s, colour in self.dots(pattern)]
