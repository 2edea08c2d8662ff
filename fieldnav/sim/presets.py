"""Realism presets for the lockstep runner: how good the camera, vision and radio are.

- ``ideal``: no delay, no noise, no loss — what a simulation without realism shows.
- ``thesis-lab``: the thesis's lab setup (4.1): 10 fps with 100 ms sampling, the robot kept
  at 13 cm/s because of that delay, a low-quality noisy camera, a 9600-baud radio.
- ``ssl``: a RoboCup small-size league setup as ER-Force's simulator models it:
  60 fps, 35 ms vision delay, position σ 1.3 mm, heading σ 0.01 rad, 3 % command loss.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Preset:
    name: str
    camera_fps: float               # frames per second
    vision_delay_s: float           # frame capture to poses reaching the planner
    camera_noise_sigma: float       # grey levels of sensor noise in the rendered frame
    position_sigma_mm: float        # noise added to perceived positions
    heading_sigma_rad: float        # noise added to perceived headings
    command_loss: float             # probability that a radio frame is lost
    top_speed_mm_s: float           # the planner's speed limit
    baud: int                       # radio link bit rate


PRESETS = {
    "ideal": Preset("ideal", camera_fps=10.0, vision_delay_s=0.0, camera_noise_sigma=0.0,
                    position_sigma_mm=0.0, heading_sigma_rad=0.0, command_loss=0.0,
                    top_speed_mm_s=130.0, baud=115200),
    "thesis-lab": Preset("thesis-lab", camera_fps=10.0, vision_delay_s=0.100, camera_noise_sigma=3.0,
                     position_sigma_mm=0.0, heading_sigma_rad=0.0, command_loss=0.0,
                     top_speed_mm_s=130.0, baud=9600),
    "ssl": Preset("ssl", camera_fps=60.0, vision_delay_s=0.035, camera_noise_sigma=2.0,
                  position_sigma_mm=1.3, heading_sigma_rad=0.01, command_loss=0.03,
                  top_speed_mm_s=250.0, baud=9600),
}


def get_preset(name: str) -> Preset:
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown preset {name!r} (presets: {', '.join(PRESETS)})") from None
