# The firmware's C sources, relative to firmware/: the one list that the Makefile
# (include), the cffi build (native_build/firmware.py) and tests/test_firmware_c.py
# read. Plain `NAME = words` lines; $(NAME) refers to an earlier list.

# The firmware itself, the same for the robot and the host.
CORE_SOURCES = src/crc24.c src/protocol.c src/pi.c src/firmware.c
# The host HAL, the emulator's one-call tick (software in the loop) and the drive it runs.
HOST_SOURCES = host/hal_host.c host/fw_host.c host/plant.c
FIRMWARE_SOURCES = $(CORE_SOURCES) $(HOST_SOURCES)
# The robot's HAL and entry point, built with the RoBIOS cross compiler (gcc68) on
# $(CORE_SOURCES) $(ROBIOS_SOURCES); on the host only compile-checked against robios/stub/.
ROBIOS_SOURCES = robios/hal_robios.c
TEST_SOURCES = tests/runner.c tests/frames.c tests/test_protocol.c tests/test_pi.c tests/test_firmware.c
