"""The robot's body: the physical facts every part of the system shares.

The emulated robot moves with these, vision expects its marker disc to be this size,
the controller plans with them and the judges measure clearance from them. They are
written here once; tests pin the copies that must live elsewhere (the firmware's C
constants, the controller's TOML defaults) against them.
"""
from __future__ import annotations

# Small-size-league robots fit a 180 mm circle (thesis 1.2.6.1): the dark marker disc.
ROBOT_RADIUS_MM = 90.0
# L, the distance between the wheels (thesis 2.3.1): the emulated robot's.
WHEEL_BASE_MM = 110.0
