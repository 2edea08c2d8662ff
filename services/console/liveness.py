"""Which processes are alive, as the console shows them: from the liveliness tokens.

Every bus session declares a token ``@alive/<role>/<label>/<host>/<pid>`` (core/bus.py)
that Zenoh withdraws when the session closes or its process dies, so a process is
alive exactly while its token is there: no topic activity is guessed from. A process
is known by its label and host; a token of a new pid under the same label is the
same process restarted. The launchers' ``up/<host>/status`` add what they supervise
(restarts, last error, processes that never came up), as ``fieldnav status`` shows.

Pure: the caller passes the token keys and the clock readings in.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from fieldnav.core.bus import alive_fields
from fieldnav.core.messages import LauncherStatus


@dataclass
class ProcessRow:
    label: str
    role: str
    host: str
    pid: int = 0
    alive: bool = False
    since_s: float = 0.0          # when it last came up or went down (the caller's clock)
    tokens: set[str] = field(default_factory=set)   # its tokens now present (a process may hold several)
    restarts: int | None = None   # from a launcher's status, when one supervises it
    last_error: str = ""

    def as_json(self, now_s: float) -> dict:
        return {"label": self.label, "role": self.role, "host": self.host, "pid": self.pid, "alive": self.alive,
                "for_s": round(max(0.0, now_s - self.since_s), 1), "restarts": self.restarts,
                "last_error": self.last_error}


class ProcessBoard:
    """Processes by (label, host), alive while one of their tokens is present."""

    def __init__(self, namespace: str = "", own_key: str | None = None) -> None:
        self.namespace = namespace
        self.own_key = own_key         # the console's own token: not listed
        self.rows: dict[tuple[str, str], ProcessRow] = {}

    def token(self, key: str, present: bool, now_s: float) -> ProcessRow | None:
        """A token appeared (present) or was withdrawn; the row it belongs to, or None."""
        if key == self.own_key:
            return None
        fields = alive_fields(key, self.namespace)
        if fields is None:
            return None
        ident = (fields["label"], fields["host"])
        row = self.rows.get(ident)
        if row is None:
            row = self.rows[ident] = ProcessRow(fields["label"], fields["role"], fields["host"], since_s=now_s)
        if present:
            row.tokens.add(key)
            row.pid, row.role = fields["pid"], fields["role"]
        else:
            row.tokens.discard(key)
        alive = bool(row.tokens)
        if alive != row.alive:
            row.alive, row.since_s = alive, now_s
        return row

    def launcher(self, status: LauncherStatus, now_s: float) -> None:
        """A launcher's report: its children's restarts and errors, and those with no token yet."""
        for p in status.processes:
            row = self.rows.get((p.label, p.host))
            if row is None:
                row = self.rows[(p.label, p.host)] = ProcessRow(p.label, p.role, p.host, pid=p.pid, since_s=now_s)
            row.restarts, row.last_error = p.restarts, p.last_error

    def snapshot(self, now_s: float) -> list[dict]:
        return [r.as_json(now_s) for r in sorted(self.rows.values(), key=lambda r: (r.host, r.label))]
