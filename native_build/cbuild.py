"""What the cffi build scripts beside this file share (they are run by `pip install`
through setup.py's cffi_modules, and are not part of the installed package).

- ``declarations``: the C headers as cffi's cdef takes them, so that every function,
  struct and constant is declared once, in its header;
- ``make_lists``: the source lists of a Makefile fragment such as firmware/sources.mk;
- ``extension``: an out-of-line API-mode extension, so the compiler checks the
  declarations against the code.
"""
from __future__ import annotations

import os
import re
from pathlib import Path

from cffi import FFI

_INCLUDE = re.compile(r'#include\s+"([^"]+)"')
_DEFINE = re.compile(r"#define\s+(\w+)\s+(.*?)\s*(?:/\*.*)?$")
_INT_LITERAL = re.compile(r"-?(?:0[xX][0-9a-fA-F]+|\d+)[uUlL]*")
_FLOAT_LITERAL = re.compile(r"-?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?([fF]?)")


def _define(line: str) -> str | None:
    """A #define as cffi's cdef takes it, or None to leave it out: integer literals as
    they are; other values (expressions) as `...`, which the compiler works out for an
    integer; float literals as a constant of their type. Defines without a value
    (include guards) are left out."""
    match = _DEFINE.match(line)
    if not match or not match[2]:
        return None
    name, value = match[1], match[2]
    if _INT_LITERAL.fullmatch(value):
        return f"#define {name} {value}"
    float_literal = _FLOAT_LITERAL.fullmatch(value)
    if float_literal:
        return f"static const {'float' if float_literal[1] else 'double'} {name};"
    return f"#define {name} ..."


def _cdef_text(header: Path) -> str:
    """A header without its preprocessor lines, except its defines of a value."""
    lines = []
    for line in header.read_text().splitlines():
        if line.startswith("#"):
            line = _define(line)
            if line is None:
                continue
        lines.append(line)
    return "\n".join(lines)


def _opaque(text: str, struct: str) -> str:
    """The text with the body of `struct NAME { ... }` replaced by cffi's `...;`: the
    compiler knows its layout, Python only passes pointers to it."""
    start = re.search(r"\bstruct\s+" + struct + r"\s*\{", text)
    if start is None:
        raise ValueError(f"struct {struct} not found in the headers")
    depth, end = 1, start.end()
    while depth:
        depth += {"{": 1, "}": -1}.get(text[end], 0)
        end += 1
    return text[:start.end()] + " ...; }" + text[end:]


def declarations(include_dir: Path, headers: list[str], opaque: tuple[str, ...] = ()) -> str:
    """The cdef text of these headers and of the project headers they include
    (`#include "name.h"` found in include_dir), each once, every header after the
    ones it includes. The structs named in opaque keep only their name (for those
    whose fields cffi cannot parse, such as arrays sized by a computed constant)."""
    done: list[str] = []

    def visit(name: str) -> None:
        if name in done:
            return
        path = include_dir / name
        for included in _INCLUDE.findall(path.read_text()):
            if (include_dir / included).exists():
                visit(included)
        done.append(name)

    for header in headers:
        visit(header)
    text = "\n".join(_cdef_text(include_dir / name) for name in done)
    for struct in opaque:
        text = _opaque(text, struct)
    return text


def make_lists(path: Path) -> dict[str, list[str]]:
    """The `NAME = words` lists of a Makefile fragment, with $(NAME) expanded."""
    lists: dict[str, list[str]] = {}
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0]
        if "=" not in line:
            continue
        name, words = (part.strip() for part in line.split("=", 1))
        lists[name] = [item for word in words.split()
                       for item in (lists[word[2:-1]] if word.startswith("$(") else [word])]
    return lists


def relative(path: Path) -> str:
    # setuptools rejects absolute source paths; relative ones work from any build folder.
    return os.path.relpath(path, Path.cwd())


def extension(module: str, cdef: str, headers: list[str], sources: list[Path], include_dir: Path,
              compile_args: list[str]) -> FFI:
    """An extension `module` of these sources, whose wrapper includes these headers."""
    builder = FFI()
    builder.cdef(cdef)
    builder.set_source(module, "\n".join(f'#include "{name}"' for name in headers),
                       sources=[relative(source) for source in sources],
                       include_dirs=[relative(include_dir)], extra_compile_args=compile_args)
    return builder
