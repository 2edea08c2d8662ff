"""cffi build script for the pixel kernels, run by `pip install` through setup.py
(cffi_modules), like the firmware's build:

- ``fieldnav._vision_kernels``: vision's colour lookup (vision/colour_lookup.c) and the
  connected components of each class in windows (vision/window_components.c);
- ``fieldnav._render_kernels``: the emulated camera's disc blending and exposure
  (field_emu/render_kernels.c).

The declarations cffi needs are read from the C headers themselves (comments and
integer constants pass through; include guards and includes are left out), so they
are written once. Out-of-line API mode: the compiler checks them against the code.
"""
import os
import re
from pathlib import Path

from cffi import FFI

HERE = Path(__file__).resolve().parent
# -O3 vectorises the per-pixel loops; no -ffast-math, which would break exact rounding.
COMPILE_ARGS = ["-std=c99", "-O3", "-Wall", "-Wextra"]
_VALUED_DEFINE = re.compile(r"#define\s+\w+\s+\S")


def declarations(header: Path) -> str:
    """A header's text as cffi's cdef takes it: without its preprocessor lines, except
    the defines of a value."""
    lines = header.read_text().splitlines()
    return "\n".join(line for line in lines if not line.startswith("#") or _VALUED_DEFINE.match(line))


def _relative(path: Path) -> str:
    # setuptools rejects absolute source paths; relative ones work from any build folder.
    return os.path.relpath(path, Path.cwd())


def kernel_builder(module: str, folder: str, names: list[str]) -> FFI:
    """An extension `module` from folder/NAME.c and NAME.h for each name."""
    source_dir = HERE / folder
    builder = FFI()
    builder.cdef("\n".join(declarations(source_dir / f"{name}.h") for name in names))
    builder.set_source(module, "\n".join(f'#include "{name}.h"' for name in names),
                       sources=[_relative(source_dir / f"{name}.c") for name in names],
                       include_dirs=[_relative(source_dir)], extra_compile_args=COMPILE_ARGS)
    return builder


vision_ffi = kernel_builder("fieldnav._vision_kernels", "vision", ["colour_lookup", "window_components"])
render_ffi = kernel_builder("fieldnav._render_kernels", "field_emu", ["render_kernels"])

if __name__ == "__main__":
    vision_ffi.compile(verbose=True)
    render_ffi.compile(verbose=True)
