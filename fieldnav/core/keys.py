"""Every Zenoh key expression, in one place (DESIGN.md §2).

Each key sits under an optional namespace (``--ns NAME`` gives ``NAME/field/poses``),
so several fields or teams can share one Zenoh network.
"""
from __future__ import annotations


class Keys:
    """Key expressions under one namespace."""

    def __init__(self, namespace: str = "") -> None:
        namespace = namespace.strip("/")
        if any(c in namespace for c in "*$?#"):
            raise ValueError(f"namespace {namespace!r} may not contain wildcards")
        self.namespace = namespace
        self._prefix = f"{namespace}/" if namespace else ""

    def _key(self, suffix: str) -> str:
        return self._prefix + suffix

    def poses(self) -> str:
        return self._key("field/poses")

    def cmd(self, robot_id: int | str) -> str:
        return self._key(f"robot/{robot_id}/cmd")

    def truth(self, robot_id: int | str) -> str:
        return self._key(f"robot/{robot_id}/truth")

    def trace(self, robot_id: int | str) -> str:
        return self._key(f"robot/{robot_id}/trace")

    def frame(self, cam: str) -> str:
        return self._key(f"camera/{cam}/frame")

    def radio_tx(self, link: str) -> str:
        return self._key(f"radio/{link}/tx")

    def radio_stats(self, link: str) -> str:
        return self._key(f"radio/{link}/stats")

    def params(self, service: str) -> str:
        """Live parameter updates for a service (the thesis's control dialog)."""
        return self._key(f"params/{service}")

    @staticmethod
    def robot_id_of(key: str) -> int:
        """The robot id in ``.../robot/<id>/...``; raises ValueError if there is none."""
        parts = key.split("/")
        for i, part in enumerate(parts[:-1]):
            if part == "robot":
                return int(parts[i + 1])
        raise ValueError(f"no robot id in key {key!r}")
