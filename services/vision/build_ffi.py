"""cffi build script: vision's C kernels as fieldnav._vision_kernels: the colour lookup
(colour_lookup.c) and the connected components of each class in windows (window_components.c).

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

typedef struct wc_component {
    int32_t window;
    int32_t colour_class;
    int32_t area;
    int32_t u0, v0, u1, v1;
    int32_t label;
    double u, v;
} wc_component_t;

int window_components(const uint8_t *table, const uint8_t *image, int image_width, int image_height,
                      ptrdiff_t image_row_bytes, const int32_t *windows, int n_windows,
                      const int32_t *floor_by_class, int label_class,
                      int32_t *label_images, wc_component_t *components, int max_components);
"""


def _relative(path: Path) -> str:
    return os.path.relpath(path, Path.cwd())


ffibuilder = FFI()
ffibuilder.cdef(CDEF)
ffibuilder.set_source(
    "fieldnav._vision_kernels",
    '#include "colour_lookup.h"\n#include "window_components.h"',
    sources=[_relative(HERE / "colour_lookup.c"), _relative(HERE / "window_components.c")],
    include_dirs=[_relative(HERE)],
    extra_compile_args=["-std=c99", "-O2", "-Wall", "-Wextra"],
)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
