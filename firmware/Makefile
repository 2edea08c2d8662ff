# Host build of the firmware and its C unit tests (software in the loop), and a
# compile check of the robot's HAL against a stub of the RoBIOS header.
# The robot build uses the RoBIOS cross compiler (gcc68) on $(CORE_SOURCES) $(ROBIOS_SOURCES).
CC ?= gcc
CFLAGS ?= -std=c99 -O2 -Wall -Wextra -Werror -pedantic
BUILD ?= ./build
INCLUDES = -Iinclude -Itests
# FIRMWARE_SOURCES, ROBIOS_SOURCES, TEST_SOURCES: the one list, also read by the cffi build.
include sources.mk

.PHONY: test robios-check clean

$(BUILD)/firmware_tests: $(FIRMWARE_SOURCES) $(TEST_SOURCES) include/*.h tests/*.h sources.mk
	mkdir -p $(BUILD)
	$(CC) $(CFLAGS) $(INCLUDES) -o $@ $(FIRMWARE_SOURCES) $(TEST_SOURCES) -lm

# The robot's HAL and entry point compile (no link) against robios/stub/eyebot.h, which
# declares only what they use, so that the robot build cannot rot unseen.
robios-check: $(ROBIOS_SOURCES:%.c=$(BUILD)/%.o)

$(BUILD)/robios/%.o: robios/%.c include/*.h robios/stub/eyebot.h
	mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -Irobios/stub -Iinclude -c $< -o $@

test: robios-check $(BUILD)/firmware_tests
	$(BUILD)/firmware_tests

clean:
	rm -rf $(BUILD)
