"""Write the small TOML files that calibration produces (Python reads TOML but has no
writer in the standard library). Handles what vision configurations hold: tables,
arrays of tables, strings, booleans, numbers, and (nested) lists of numbers."""
from __future__ import annotations

import math
from typing import Any


def _scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"TOML cannot hold {value!r}")
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_scalar(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def _is_table_array(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _write_table(lines: list[str], path: str, table: dict, header: str | None) -> None:
    plain = {k: v for k, v in table.items() if not isinstance(v, dict) and not _is_table_array(v)}
    if header is not None and (plain or not table):
        lines.append(header)
    for key, value in plain.items():
        lines.append(f"{key} = {_scalar(value)}")
    if plain:
        lines.append("")
    for key, value in table.items():
        name = f"{path}.{key}" if path else key
        if isinstance(value, dict):
            _write_table(lines, name, value, f"[{name}]")
        elif _is_table_array(value):
            for item in value:
                _write_table(lines, name, item, f"[[{name}]]")
                if not item:
                    lines.append("")


def dumps(data: dict, comment: str = "") -> str:
    lines = [f"# {line}" if line else "#" for line in comment.splitlines()]
    if lines:
        lines.append("")
    _write_table(lines, "", data, None)
    return "\n".join(lines).rstrip() + "\n"
