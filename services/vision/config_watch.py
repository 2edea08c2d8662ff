"""Notice a changed configuration file between frames, so a running service picks up
a new calibration without restarting.

The file's identity (modification time, size, inode) is compared on each poll: a
stat call, ~1 µs. A changed file is loaded; if it does not load, the error is
reported once and the caller keeps its previous configuration until the file
changes again.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Generic, TypeVar

C = TypeVar("C")


class ConfigWatch(Generic[C]):
    def __init__(self, path: str | Path, load: Callable[[Path], C]):
        self.path = Path(path)
        self._load = load
        self._seen = self._identity()

    def _identity(self) -> tuple | None:
        try:
            st = os.stat(self.path)
        except FileNotFoundError:
            return None
        return st.st_mtime_ns, st.st_size, st.st_ino

    def poll(self) -> tuple[C | None, str | None]:
        """(new config, None) after a good change, (None, error) after a bad one,
        (None, None) when nothing changed."""
        identity = self._identity()
        if identity == self._seen:
            return None, None
        self._seen = identity
        if identity is None:
            return None, f"{self.path}: file not found (keeping the previous configuration)"
        try:
            return self._load(self.path), None
        except ValueError as exc:  # VisionConfigError and friends name the file and field
            return None, f"{exc} (keeping the previous configuration)"
