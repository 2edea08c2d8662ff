"""cffi build script for the pixel kernels, run by `pip install` through setup.py
(cffi_modules), like the firmware's build:

- ``fieldnav._vision_kernels``: vision's colour lookup (services/vision/colour_lookup.c),
  the connected components of each class in windows (vision/window_components.c) and
  the candidate pass's regions on its sparse grid (vision/candidate_regions.c);
- ``fieldnav._render_kernels``: the emulated camera's disc blending and exposure
  (services/field_emu/render_kernels.c);
- ``fieldnav._planner_kernels``: A* and line of sight on the planning grid (services/planner/grid_astar.c),
  the exact distances of an obstacle's window of it (planner/sampled_distances.c), the closest outline point in the sensor range (planner/sensing.c) and the robot's place on
  its path (planner/path_geometry.c).

The declarations cffi needs are read from the C headers themselves (cbuild.declarations),
so they are written once. Out-of-line API mode: the compiler checks them against the code.
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))   # cffi runs this file, not as a module
from cbuild import declarations, extension  # noqa: E402

SERVICES = Path(__file__).resolve().parents[1] / "services"
# -O3 vectorises the per-pixel loops; no -ffast-math, which would break exact rounding.
COMPILE_ARGS = ["-std=c99", "-O3", "-Wall", "-Wextra"]


def kernel_builder(module: str, folder: str, names: list[str]):
    """An extension `module` from services/folder/NAME.c and NAME.h for each name."""
    source_dir = SERVICES / folder
    headers = [f"{name}.h" for name in names]
    return extension(module, declarations(source_dir, headers), headers,
                     [source_dir / f"{name}.c" for name in names], source_dir, COMPILE_ARGS)


vision_ffi = kernel_builder("fieldnav._vision_kernels", "vision", ["colour_lookup", "window_components", "candidate_regions"])
render_ffi = kernel_builder("fieldnav._render_kernels", "field_emu", ["render_kernels"])
planner_ffi = kernel_builder("fieldnav._planner_kernels", "planner", ["grid_astar", "sampled_distances", "sensing", "path_geometry"])

if __name__ == "__main__":
    vision_ffi.compile(verbose=True)
    render_ffi.compile(verbose=True)
    planner_ffi.compile(verbose=True)
