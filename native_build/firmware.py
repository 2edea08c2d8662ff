"""cffi build script: the robot firmware's C sources plus the host HAL as fieldnav._firmware.

Run by `pip install` through setup.py (cffi_modules). The sources are those of
firmware/sources.mk, the list the Makefile builds; the declarations are read from
firmware/include/*.h (cbuild.declarations), so nothing is declared twice. Out-of-line
API mode: the compiler checks them against the code.
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))   # cffi runs this file, not as a module
from cbuild import declarations, extension, make_lists  # noqa: E402

FIRMWARE = Path(__file__).resolve().parents[1] / "firmware"
INCLUDE = FIRMWARE / "include"
# What the emulator calls: the firmware, the host HAL, the one-call tick and the drive, with the
# headers they include (hal.h, protocol.h, pi.h).
HEADERS = ["crc24.h", "firmware.h", "hal_host.h", "fw_host.h", "plant.h"]
# Opaque to Python (cbuild.declarations): their arrays are sized by computed constants,
# which cffi cannot parse, and Python only hands them to the C functions.
OPAQUE_STRUCTS = ("proto_parser", "fw_state")
COMPILE_ARGS = ["-std=c99", "-O2", "-Wall", "-Wextra"]

ffibuilder = extension("fieldnav._firmware", declarations(INCLUDE, HEADERS, OPAQUE_STRUCTS), HEADERS,
                       [FIRMWARE / source for source in make_lists(FIRMWARE / "sources.mk")["FIRMWARE_SOURCES"]],
                       INCLUDE, COMPILE_ARGS)

if __name__ == "__main__":
    ffibuilder.compile(verbose=True)
