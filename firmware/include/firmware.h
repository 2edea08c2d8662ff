/* Robot-side application (thesis 3.5, 3.6.2): radio commands in, PI wheel loop out.
 *
 * All state lives in one fw_state_t, so several robots run in one host process.
 * The serial side (fw_rx_byte, from the main loop) and the 10 ms timer side
 * (fw_tick_10ms, from the timer interrupt) share only the pending command, which the
 * serial side publishes and the tick side consumes.
 */
#ifndef FIELDNAV_FIRMWARE_H
#define FIELDNAV_FIRMWARE_H

#include <stddef.h>
#include <stdint.h>
#include "hal.h"
#include "pi.h"
#include "protocol.h"

#define FW_TICK_MS 10                    /* timer interrupt period (thesis 3.5) */
#define FW_CMD_TIMEOUT_MS 250            /* wheels stop this long after the last valid command */
#define FW_RX_IDLE_TICKS 2               /* an open frame silent for this many ticks was cut short */
/* An exit is obeyed only when the same exit entry comes in two frames with consecutive
 * SEQ at most this far apart, so that no single frame, however corrupted, ends the
 * program (PROTOCOL.md, "Exit needs two frames"). The radio sends the pair back to back. */
#define FW_EXIT_CONFIRM_MS 100
/* PI gains, duty % per (mm/s) and duty % per (mm/s·s); tuned on the emulated robot
 * (services/robot_emu/robot.py RobotParams, tests/test_robot_emu.py step response). */
#define FW_KP_PCT_PER_MM_S 0.06f
#define FW_KI_PCT_PER_MM 3.0f
#define FW_DUTY_LIMIT_PCT 100.0f
/* Wheel travel per encoder count: 2π · 25 mm wheel radius / 3000 counts per wheel turn. */
#define FW_MM_PER_COUNT 0.05235988f

typedef struct fw_config {
    uint8_t addr;                 /* this robot's ADDR in radio frames */
    uint32_t cmd_timeout_ms;
    float kp_pct_per_mm_s;
    float ki_pct_per_mm;
    float duty_limit_pct;
    float mm_per_count;
} fw_config_t;

/* A command as the firmware accepted it, with velocities converted to mm/s. */
typedef struct fw_command {
    uint8_t id;
    uint8_t seq;
    uint8_t mode;                 /* enum proto_mode */
    int16_t vl_mm_s;
    int16_t vr_mm_s;
} fw_command_t;

typedef struct fw_counters {
    uint32_t frames_ok;
    uint32_t bad_crc;
    uint32_t bad_length;
    uint32_t truncated;
    uint32_t bytes_skipped;
    uint32_t no_entry_for_me;
    uint32_t bad_ctrl;
    uint32_t commands_ok;         /* valid entries for this robot */
    uint32_t exit_unconfirmed;    /* exit entries that did not (yet) confirm an earlier one */
    uint32_t feed_overflow;       /* fw_feed commands that did not fit the caller's array */
} fw_counters_t;

typedef struct fw_state {
    hal_t *hal;
    fw_config_t config;
    proto_parser_t parser;
    pi_controller_t pi[HAL_WHEELS];
    /* Published by the serial side, consumed by the tick. */
    volatile uint8_t pending_ready;
    volatile uint8_t pending_mode;
    volatile int16_t pending_vl_mm_s, pending_vr_mm_s;
    volatile uint32_t last_cmd_ms;
    volatile uint8_t have_cmd;
    /* The first exit of a pair, waiting for its confirmation (serial side only). */
    uint8_t exit_armed, exit_seq;
    proto_entry_t exit_entry;
    uint32_t exit_ms;
    /* Tick side. */
    int32_t last_count[HAL_WHEELS];
    uint8_t have_counts;
    float ref_mm_s[HAL_WHEELS];
    float measured_mm_s[HAL_WHEELS];
    int duty_pct[HAL_WHEELS];
    uint8_t failsafe;
    uint8_t running;
    volatile uint8_t ticks_since_rx;  /* ticks since the last received byte, saturating */
    uint32_t no_entry_for_me, bad_ctrl, commands_ok, exit_unconfirmed, feed_overflow;
} fw_state_t;

void fw_default_config(fw_config_t *config);
/* Start with the default configuration except for addr and timeout. */
void fw_init(fw_state_t *fw, hal_t *hal, uint8_t addr, uint32_t cmd_timeout_ms);
void fw_init_config(fw_state_t *fw, hal_t *hal, const fw_config_t *config);

void fw_rx_byte(fw_state_t *fw, uint8_t byte);
/* Drain the HAL's serial receive buffer through the parser (robot main loop). */
void fw_poll_serial(fw_state_t *fw);
/* Feed bytes and also report every entry of every valid frame (any address) into out;
 * returns how many were written (at most max_out; the rest count as feed_overflow). */
size_t fw_feed(fw_state_t *fw, const uint8_t *data, size_t n, fw_command_t *out, size_t max_out);

/* The line is idle: close a frame left open (see proto_flush), reporting like fw_feed. */
size_t fw_rx_idle(fw_state_t *fw, fw_command_t *out, size_t max_out);

/* Serial side: close a frame that received no byte for FW_RX_IDLE_TICKS ticks (at least
 * one whole tick, about ten byte times at 9600 baud). fw_poll_serial calls it. */
void fw_check_rx_idle(fw_state_t *fw);

/* The 10 ms timer task: failsafe, encoder speeds, PI, motor duties. */
void fw_tick_10ms(fw_state_t *fw);
void fw_tick_callback(void *fw);

float fw_ref_mm_s(const fw_state_t *fw, int wheel);
float fw_measured_mm_s(const fw_state_t *fw, int wheel);
int fw_duty_pct(const fw_state_t *fw, int wheel);
int fw_running(const fw_state_t *fw);
int fw_failsafe(const fw_state_t *fw);
void fw_get_counters(const fw_state_t *fw, fw_counters_t *out);

#endif
