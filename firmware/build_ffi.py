"""cffi build script: compiles the firmware sources with the host HAL into fieldnav._firmware."""
from pathlib import Path
from cffi import FFI

HERE = Path(__file__).resolve().parent
ffibuilder = FFI()
ffibuilder.cdef("int fw_version(void);")
ffibuilder.set_source("fieldnav._firmware", "int fw_version(void){return 1;}")
