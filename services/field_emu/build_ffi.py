"""cffi build script: the emulated camera's pixel kernels (render_kernels.c) as fieldnav._render_kernels.

Run by `pip install` through setup.py (cffi_modules), like the firmware's build.
"""
import os
from pathlib import Path

from cffi import FFI

HERE = Path(__file__).resolve().parent

CDEF = """
void blend_coverage(uint8_t *canvas, int width, int height, ptrdiff_t canvas_row_bytes,
                    const float *coverage, int size, int u0, int v0,
                    float blue, float green, float red);
void expose(const uint8_t *low, ptrdiff_t low_row, const float *gain, ptrdiff_t gain_row,
            const int16_t *noise, ptrdiff_t noise_row, uint8_t *out, ptrdiff_t out_row,
            int width, int height);
"""


def _relative(path: Path) -> str:
    return os.path.relpath(path, Path.cwd())


ffibuilder = FFI()
ffibuilder.cdef(CDEF)
ffibuilder.set_source(
    "fieldnav._render_kernels",
    '#include "render_kernels.h"',
    sources=[_relative(HERE / "render_kernels.c")],
    include_dirs=[_relative(HERE)],
    # -O3 vectorises the per-pixel loops; no -ffast-math, which would break exact rounding.
    extra_compile_args=["-std=c99", "-O3", "-Wall", "-Wextra"],
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
