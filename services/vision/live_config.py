"""Vision's thresholds changed live (``params/vision``), pure: validated as a whole, all or nothing.

The thesis tuned the segmentation online (3.3: hue and saturation thresholds per
colour class, then area thresholds). A change names fields as ``CLASS.FIELD`` for the
colour classes of fieldnav/data/vision.toml's ``[threshold.CLASS]`` tables
(``goal.hue_min=10``, ``obstacle.sat_min=120``) and ``area.FIELD`` for ``[area]``
(``area.min_goal_px=60``); each is checked exactly as in a config file
(services/vision/config.py). Everything else (marker paint, geometry, tracker) is
the camera's set-up and changes only through the config file.
"""
from __future__ import annotations

import dataclasses
import threading

from fieldnav.core.messages import ParamsAnswer, ParamsChange
from fieldnav.core.tomlfields import FieldError, Table
from fieldnav.services.vision.config import (COLOUR_CLASSES, VisionConfig, VisionConfigError, _parse_area,
                                             _parse_threshold)

SERVICE = "vision"
SOURCE = "params/vision"
AREA = "area"


def live_values(config: VisionConfig) -> dict[str, int]:
    """Every live-changeable value, by its ``CLASS.FIELD`` name."""
    values = {}
    for table in (*COLOUR_CLASSES, AREA):
        for name, value in dataclasses.asdict(getattr(config, table)).items():
            values[f"{table}.{name}"] = value
    return values


def apply_live_change(config: VisionConfig, values: dict) -> VisionConfig:
    """``config`` with ``values`` applied; VisionConfigError naming the field if any is bad."""
    by_table: dict[str, dict] = {}
    unknown = []
    for name, value in values.items():
        table, _, field = str(name).partition(".")
        if table not in (*COLOUR_CLASSES, AREA) or not field:
            unknown.append(str(name))
            continue
        by_table.setdefault(table, {})[field] = value
    if unknown:
        raise VisionConfigError(f"{SOURCE}: unknown threshold{'s' if len(unknown) > 1 else ''} "
                                f"{', '.join(sorted(unknown))} (known: CLASS.hue_min|hue_max|sat_min|val_min for "
                                f"CLASS in {', '.join(COLOUR_CLASSES)}; area.min_patch_px|min_goal_px|min_obstacle_px)")
    replaced = {}
    for table, fields in by_table.items():
        merged = {**dataclasses.asdict(getattr(config, table)), **fields}
        t = Table(merged, SOURCE, where=table, error=VisionConfigError)
        replaced[table] = _parse_area(t) if table == AREA else _parse_threshold(t)
    return dataclasses.replace(config, **replaced) if replaced else config


class LiveConfig:
    """The hand-over between the query handler (Zenoh's thread) and the frame loop."""

    def __init__(self, config: VisionConfig) -> None:
        self._lock = threading.Lock()
        self._current = config
        self._pending: VisionConfig | None = None

    def answer(self, change: ParamsChange, now_ns: int) -> ParamsAnswer:
        with self._lock:
            try:
                new = apply_live_change(self._current, change.values)
            except FieldError as exc:
                return ParamsAnswer(seq=change.seq, stamp_ns=now_ns, service=SERVICE, applied=False,
                                    reason=str(exc), values=live_values(self._current))
            self._current = self._pending = new
        return ParamsAnswer(seq=change.seq, stamp_ns=now_ns, service=SERVICE, applied=True, values=live_values(new))

    def values(self) -> dict:
        with self._lock:
            return live_values(self._current)

    def reloaded(self, config: VisionConfig) -> None:
        """A config file was reloaded: it is the base for later live changes."""
        with self._lock:
            self._current = config
            self._pending = None

    def take(self) -> VisionConfig | None:
        """The configuration to use from the next frame on, once per change."""
        with self._lock:
            pending, self._pending = self._pending, None
        return pending
