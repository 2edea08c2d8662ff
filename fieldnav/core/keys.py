"""Key expressions under one namespace, built from the topic table (topics.py).

Each key sits under an optional namespace (``--ns NAME`` gives ``NAME/field/poses``),
so several fields or teams can share one Zenoh network (DESIGN.md §2).
"""
from __future__ import annotations

from fieldnav.core.topics import BY_NAME

_WILDCARD_CHARS = "*$?#"
# Liveliness tokens live under this verbatim chunk: no `*`/`**` on the data keys matches it.
ALIVE = "@alive"


def check_namespace(namespace: str) -> str:
    """The namespace without outer slashes; ValueError for one no key can sit under."""
    namespace = namespace.strip("/")
    if any(c in namespace for c in _WILDCARD_CHARS):
        raise ValueError(f"namespace {namespace!r} may not contain wildcards or '$', '?', '#'")
    if namespace and any(not part for part in namespace.split("/")):
        raise ValueError(f"namespace {namespace!r} has an empty segment ('//')")
    return namespace


class Keys:
    """Key expressions under one namespace; ``"*"`` for an id or name means every one."""

    def __init__(self, namespace: str = "") -> None:
        self.namespace = check_namespace(namespace)

    def of(self, topic: str, **values: object) -> str:
        return BY_NAME[topic].key(self.namespace, **values)

    def poses(self) -> str:
        return self.of("poses")

    def cam_poses(self, cam: str) -> str:
        """One camera's poses, for the fusion service (``"*"``: every camera's)."""
        return self.of("cam_poses", cam=cam)

    def cmd(self, robot_id: int | str) -> str:
        return self.of("cmd", robot=robot_id)

    def truth(self, robot_id: int | str) -> str:
        return self.of("truth", robot=robot_id)

    def trace(self, robot_id: int | str) -> str:
        return self.of("trace", robot=robot_id)

    def frame(self, cam: str) -> str:
        return self.of("frame", cam=cam)

    def radio_tx(self, link: str) -> str:
        return self.of("radio_tx", link=link)

    def radio_stats(self, link: str) -> str:
        return self.of("radio_stats", link=link)

    def params(self) -> str:
        """Live parameter changes for the planner (the thesis's control dialog)."""
        return self.of("params")

    def vision_params(self) -> str:
        return self.of("vision_params")

    def camera_control(self, cam: str) -> str:
        return self.of("camera_control", cam=cam)

    def radio_control(self, link: str) -> str:
        return self.of("radio_control", link=link)

    def halt(self) -> str:
        return self.of("halt")

    def goal(self, robot_id: int | str) -> str:
        return self.of("goal", robot=robot_id)

    @staticmethod
    def robot_id_of(key: str) -> int:
        """The robot id in ``.../robot/<id>/...``; raises ValueError if there is none."""
        parts = key.split("/")
        for i, part in enumerate(parts[:-1]):
            if part == "robot":
                return int(parts[i + 1])
        raise ValueError(f"no robot id in key {key!r}")
