"""Typed reads from parsed TOML tables, with errors that name the file and the field.

Scene files and topology files are written by people; a mistake must come back as
one line saying which file, which field and what is wrong.
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any


class FieldError(ValueError):
    """A bad value in a configuration file: ``file: field: problem``."""


_MISSING = object()


def load_toml(path: str | Path, error: type[FieldError] = FieldError) -> dict[str, Any]:
    path = Path(path)
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise error(f"{path}: file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None


class Table:
    """A TOML table together with where it came from, for error messages."""

    def __init__(self, data: Any, source: str, where: str = "", error: type[FieldError] = FieldError):
        self.source = source
        self.where = where
        self.error = error
        if not isinstance(data, dict):
            raise self.fail(where or "(top)", f"expected a table, got {type(data).__name__}")
        self.data = data

    def name(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def fail(self, field: str, problem: str) -> FieldError:
        return self.error(f"{self.source}: {field}: {problem}")

    def has(self, key: str) -> bool:
        return key in self.data

    def check_known(self, allowed: set[str]) -> None:
        unknown = sorted(set(self.data) - allowed)
        if unknown:
            raise self.fail(self.name(unknown[0]), f"unknown field (known: {', '.join(sorted(allowed))})")

    def _get(self, key: str, default: Any) -> Any:
        if key in self.data:
            return self.data[key]
        if default is _MISSING:
            raise self.fail(self.name(key), "missing")
        return default

    def number(self, key: str, default: Any = _MISSING, *, min: float | None = None,
               max: float | None = None, positive: bool = False) -> float:
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(self.name(key), f"expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.fail(self.name(key), f"must be finite, got {value!r}")
        if positive and value <= 0:
            raise self.fail(self.name(key), f"must be > 0, got {value:g}")
        if min is not None and value < min:
            raise self.fail(self.name(key), f"must be >= {min:g}, got {value:g}")
        if max is not None and value > max:
            raise self.fail(self.name(key), f"must be <= {max:g}, got {value:g}")
        return value

    def integer(self, key: str, default: Any = _MISSING, *, min: int | None = None,
                max: int | None = None) -> int:
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(self.name(key), f"expected an integer, got {value!r}")
        if min is not None and value < min:
            raise self.fail(self.name(key), f"must be >= {min}, got {value}")
        if max is not None and value > max:
            raise self.fail(self.name(key), f"must be <= {max}, got {value}")
        return value

    def string(self, key: str, default: Any = _MISSING, *, choices: tuple[str, ...] | None = None) -> str:
        value = self._get(key, default)
        if not isinstance(value, str):
            raise self.fail(self.name(key), f"expected a string, got {value!r}")
        if choices is not None and value not in choices:
            raise self.fail(self.name(key), f"must be one of {', '.join(choices)}; got {value!r}")
        return value

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        value = self._get(key, default)
        if not isinstance(value, bool):
            raise self.fail(self.name(key), f"expected true or false, got {value!r}")
        return value

    def point(self, key: str, default: Any = _MISSING) -> tuple[float, float]:
        value = self._get(key, default)
        if (not isinstance(value, (list, tuple)) or len(value) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
            raise self.fail(self.name(key), f"expected [x, y] numbers, got {value!r}")
        return float(value[0]), float(value[1])

    def points(self, key: str, *, min_count: int = 1) -> list[tuple[float, float]]:
        value = self._get(key, _MISSING)
        if not isinstance(value, list) or len(value) < min_count:
            raise self.fail(self.name(key), f"expected a list of at least {min_count} [x, y] points")
        out = []
        for i, p in enumerate(value):
            if (not isinstance(p, (list, tuple)) or len(p) != 2
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in p)):
                raise self.fail(f"{self.name(key)}[{i}]", f"expected [x, y] numbers, got {p!r}")
            out.append((float(p[0]), float(p[1])))
        return out

    def strings(self, key: str, default: Any = _MISSING) -> list[str]:
        value = self._get(key, default)
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise self.fail(self.name(key), f"expected a list of strings, got {value!r}")
        return list(value)

    def table(self, key: str, default: Any = _MISSING) -> "Table":
        value = self._get(key, default)
        return Table(value, self.source, self.name(key), self.error)

    def tables(self, key: str) -> list["Table"]:
        value = self._get(key, [])
        if not isinstance(value, list):
            raise self.fail(self.name(key), "expected an array of tables ([[...]])")
        return [Table(v, self.source, f"{self.name(key)}[{i}]", self.error) for i, v in enumerate(value)]
