# Host build of the firmware and its C unit tests (software in the loop).
# The robot build uses the RoBIOS cross compiler (gcc68) on src/*.c robios/*.c.
CC ?= gcc
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror -pedantic
BUILD ?= ./build
INCLUDES = -Iinclude -Itests
FIRMWARE_SOURCES = src/crc16.c src/protocol.c src/pi.c src/firmware.c host/hal_host.c
TEST_SOURCES = tests/runner.c tests/frames.c tests/test_protocol.c tests/test_pi.c tests/test_firmware.c

.PHONY: test clean

$(BUILD)/firmware_tests: $(FIRMWARE_SOURCES) $(TEST_SOURCES) include/*.h tests/*.h
	mkdir -p $(BUILD)
	$(CC) $(CFLAGS) $(INCLUDES) -o $@ $(FIRMWARE_SOURCES) $(TEST_SOURCES) -lm

test: $(BUILD)/firmware_tests
	$(BUILD)/firmware_tests

clean:
	rm -rf $(BUILD)
