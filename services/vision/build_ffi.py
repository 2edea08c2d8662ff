"""cffi build script: vision's colour lookup kernel (colour_lookup.c) as fieldnav._colour_lookup.

Run by `pip install` through setup.py (cffi_modules), like the firmware's build.
"""
import os
from pathlib import Path

from cffi import FFI

HERE = Path(__file__).resolve().parent

CDEF = """
void colour_lookup(const uint8_t *table, const uint8_t *src, ptrdiff_t src_row_bytes,
                   ptrdiff_t src_pixel_bytes, int width, int height,
                   uint8_t *dst, ptrdiff_t dst_row_bytes);
int colour_lookup_windows(const uint8_t *table, const uint8_t *image, int image_width, int image_height,
                          ptrdiff_t image_row_bytes, const int32_t *windows, int n_windows,
                          uint8_t *bits, uint8_t *owner, int mosaic_width, int mosaic_height,
                          uint8_t *present);
"""


def _relative(path: Path) -> str:
    return os.path.relpath(path, Path.cwd())


ffibuilder = FFI()
ffibuilder.cdef(CDEF)
ffibuilder.set_source(
    "fieldnav._colour_lookup",
    '#include "colour_lookup.h"',
    sources=[_relative(HERE / "colour_lookup.c")],
    include_dirs=[_relative(HERE)],
    extra_compile_args=["-std=c99", "-O2", "-Wall", "-Wextra"],
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
