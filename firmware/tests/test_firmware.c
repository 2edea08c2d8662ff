/* Firmware tests under a fake clock: failsafe, control bytes, speed loop, instances. */
#include <string.h>
#include "check.h"
#include "firmware.h"
#include "frames.h"
#include "hal_host.h"
#include "tests.h"

typedef struct robot {
    hal_t hal;
    fw_state_t fw;
} robot_t;

static void start(robot_t *r, uint8_t addr, uint32_t timeout_ms)
{
    hal_host_init(&r->hal);
    fw_init(&r->fw, &r->hal, addr, timeout_ms);
}

static void send_drive(robot_t *r, uint8_t addr, int8_t vl, int8_t vr)
{
    uint8_t buf[TEST_FRAME_MAX_BYTES];
    size_t n = make_drive_frame(buf, 0, addr, vl, vr);
    size_t i;
    for (i = 0; i < n; i++)
        fw_rx_byte(&r->fw, buf[i]);
}

static void send_ctrl_seq(robot_t *r, uint8_t addr, uint8_t ctrl, uint8_t seq)
{
    uint8_t buf[TEST_FRAME_MAX_BYTES];
    proto_entry_t entry;
    size_t n, i;
    entry.addr = addr;
    entry.ctrl = ctrl;
    entry.vl = 50;
    entry.vr = 50;
    n = make_frame(buf, seq, &entry, 1);
    for (i = 0; i < n; i++)
        fw_rx_byte(&r->fw, buf[i]);
}

static void send_ctrl(robot_t *r, uint8_t addr, uint8_t ctrl)
{
    send_ctrl_seq(r, addr, ctrl, 0);
}

/* Advance the fake clock by one tick and run the timer task. */
static void tick(robot_t *r)
{
    fw_tick_10ms(&r->fw);
    hal_host_set_clock_ms(&r->hal, r->hal.clock_ms + FW_TICK_MS);
}

void test_fw_starts_in_failsafe(void)
{
    robot_t r;
    start(&r, 1, 250);
    tick(&r);
    CHECK(fw_failsafe(&r.fw));
    CHECK(fw_duty_pct(&r.fw, HAL_LEFT) == 0 && fw_duty_pct(&r.fw, HAL_RIGHT) == 0);
    CHECK(fw_running(&r.fw));
}

void test_fw_command_sets_references(void)
{
    robot_t r;
    start(&r, 1, 250);
    send_drive(&r, 1, 100, -40);
    tick(&r);
    CHECK(!fw_failsafe(&r.fw));
    CHECK_NEAR(fw_ref_mm_s(&r.fw, HAL_LEFT), 100.0, 1e-6);
    CHECK_NEAR(fw_ref_mm_s(&r.fw, HAL_RIGHT), -40.0, 1e-6);
}

void test_fw_failsafe_at_timeout(void)
{
    robot_t r;
    start(&r, 1, 250);
    hal_host_set_clock_ms(&r.hal, 1000);
    send_drive(&r, 1, 100, 100);
    hal_host_set_clock_ms(&r.hal, 1240);
    tick(&r);                                   /* at 1240 ms: 240 ms old */
    CHECK(!fw_failsafe(&r.fw));
    CHECK_NEAR(fw_ref_mm_s(&r.fw, HAL_LEFT), 100.0, 1e-6);
    tick(&r);                                   /* at 1250 ms: timed out */
    CHECK(fw_failsafe(&r.fw));
    CHECK(fw_ref_mm_s(&r.fw, HAL_LEFT) == 0.0f && fw_ref_mm_s(&r.fw, HAL_RIGHT) == 0.0f);
    /* A fresh command lifts the failsafe. */
    send_drive(&r, 1, 30, 30);
    tick(&r);
    CHECK(!fw_failsafe(&r.fw));
    CHECK_NEAR(fw_ref_mm_s(&r.fw, HAL_RIGHT), 30.0, 1e-6);
}

void test_fw_failsafe_configurable_timeout(void)
{
    robot_t r;
    int k;
    start(&r, 1, 100);
    send_drive(&r, 1, 100, 100);
    for (k = 0; k < 10; k++)
        tick(&r);                               /* ticks at 0 .. 90 ms */
    CHECK(!fw_failsafe(&r.fw));
    tick(&r);                                   /* at 100 ms */
    CHECK(fw_failsafe(&r.fw));
}

void test_fw_failsafe_resets_integrators(void)
{
    robot_t r;
    int k;
    start(&r, 1, 250);
    send_drive(&r, 1, 100, 100);
    for (k = 0; k < 10; k++)
        tick(&r);                               /* wheel blocked: integral grows */
    CHECK(r.fw.pi[HAL_LEFT].integral > 0.0f);
    for (k = 0; k < 20; k++)
        tick(&r);
    CHECK(fw_failsafe(&r.fw));
    CHECK(r.fw.pi[HAL_LEFT].integral == 0.0f && r.fw.pi[HAL_RIGHT].integral == 0.0f);
    CHECK(fw_duty_pct(&r.fw, HAL_LEFT) == 0);
}

void test_fw_frame_for_others_does_not_refresh(void)
{
    robot_t r;
    fw_counters_t counters;
    int k;
    start(&r, 1, 250);
    send_drive(&r, 1, 100, 100);
    for (k = 0; k < 30; k++) {
        send_drive(&r, 2, 100, 100);            /* someone else's frame every 10 ms */
        tick(&r);
    }
    CHECK(fw_failsafe(&r.fw));
    fw_get_counters(&r.fw, &counters);
    CHECK(counters.no_entry_for_me == 30);
    CHECK(counters.frames_ok == 31);
    CHECK(counters.commands_ok == 1);
}

void test_fw_stop_zeroes_wheels(void)
{
    robot_t r;
    int k;
    start(&r, 1, 250);
    send_drive(&r, 1, 100, 100);
    for (k = 0; k < 5; k++)
        tick(&r);
    send_ctrl(&r, 1, PROTO_STOP);
    tick(&r);
    CHECK(fw_ref_mm_s(&r.fw, HAL_LEFT) == 0.0f && fw_ref_mm_s(&r.fw, HAL_RIGHT) == 0.0f);
    CHECK(fw_duty_pct(&r.fw, HAL_LEFT) == 0 && fw_duty_pct(&r.fw, HAL_RIGHT) == 0);
    CHECK(fw_running(&r.fw));
    CHECK(!fw_failsafe(&r.fw));
}

/* Drive at 100 mm/s for a few ticks, so that a stop or exit shows. */
static void start_driving(robot_t *r)
{
    int k;
    start(r, 1, 250);
    send_drive(r, 1, 100, 100);
    for (k = 0; k < 5; k++)
        tick(r);
}

void test_fw_exit_stops_program(void)
{
    robot_t r;
    fw_counters_t counters;
    start_driving(&r);
    CHECK(hal_host_duty(&r.hal, HAL_LEFT) > 0);
    send_ctrl_seq(&r, 1, PROTO_EXIT, 255);
    send_ctrl_seq(&r, 1, PROTO_EXIT, 0);       /* the next SEQ, wrapped */
    tick(&r);
    CHECK(!fw_running(&r.fw));
    CHECK(hal_host_duty(&r.hal, HAL_LEFT) == 0 && hal_host_duty(&r.hal, HAL_RIGHT) == 0);
    CHECK(r.hal.released);
    /* The program has ended: later commands are not read. */
    send_drive(&r, 1, 100, 100);
    tick(&r);
    fw_get_counters(&r.fw, &counters);
    CHECK(counters.frames_ok == 3);
    CHECK(counters.exit_unconfirmed == 1);
    CHECK(hal_host_duty(&r.hal, HAL_LEFT) == 0);
}

void test_fw_single_exit_only_stops_wheels(void)
{
    robot_t r;
    int k;
    start_driving(&r);
    send_ctrl_seq(&r, 1, PROTO_EXIT, 5);
    for (k = 0; k < 30; k++)
        tick(&r);
    CHECK(fw_running(&r.fw));
    CHECK(!r.hal.released);
    CHECK(fw_ref_mm_s(&r.fw, HAL_LEFT) == 0.0f && fw_ref_mm_s(&r.fw, HAL_RIGHT) == 0.0f);
    /* Still listening: a drive command is obeyed. */
    send_drive(&r, 1, 60, 60);
    tick(&r);
    CHECK_NEAR(fw_ref_mm_s(&r.fw, HAL_LEFT), 60.0, 1e-6);
}

void test_fw_exit_pair_needs_consecutive_seq(void)
{
    robot_t r;
    start_driving(&r);
    send_ctrl_seq(&r, 1, PROTO_EXIT, 5);
    send_ctrl_seq(&r, 1, PROTO_EXIT, 5);       /* a repeat of the same frame */
    send_ctrl_seq(&r, 1, PROTO_EXIT, 7);       /* a gap */
    tick(&r);
    CHECK(fw_running(&r.fw));
    send_ctrl_seq(&r, 1, PROTO_EXIT, 8);       /* confirms 7 */
    tick(&r);
    CHECK(!fw_running(&r.fw));
}

void test_fw_exit_pair_needs_100_ms(void)
{
    robot_t r;
    start_driving(&r);
    send_ctrl_seq(&r, 1, PROTO_EXIT, 5);
    hal_host_set_clock_ms(&r.hal, r.hal.clock_ms + FW_EXIT_CONFIRM_MS + 1);
    send_ctrl_seq(&r, 1, PROTO_EXIT, 6);       /* too late: arms again instead */
    tick(&r);
    CHECK(fw_running(&r.fw));
    hal_host_set_clock_ms(&r.hal, r.hal.clock_ms + FW_EXIT_CONFIRM_MS - FW_TICK_MS);
    send_ctrl_seq(&r, 1, PROTO_EXIT, 7);       /* 100 ms after 6 */
    tick(&r);
    CHECK(!fw_running(&r.fw));
}

void test_fw_exit_pair_broken_by_other_command(void)
{
    robot_t r;
    uint8_t buf[TEST_FRAME_MAX_BYTES];
    proto_entry_t entry = {1, PROTO_EXIT, 0, 0};
    size_t n, i;
    start_driving(&r);
    send_ctrl_seq(&r, 1, PROTO_EXIT, 5);
    send_ctrl_seq(&r, 1, PROTO_DRIVE, 6);
    send_ctrl_seq(&r, 1, PROTO_EXIT, 7);       /* the drive disarmed 5; this arms */
    n = make_frame(buf, 8, &entry, 1);         /* an exit entry other than 7's (VL, VR 0) */
    for (i = 0; i < n; i++)
        fw_rx_byte(&r.fw, buf[i]);
    tick(&r);
    CHECK(fw_running(&r.fw));
}

void test_fw_reserved_mode_ignored(void)
{
    robot_t r;
    fw_counters_t counters;
    start(&r, 1, 250);
    send_ctrl(&r, 1, PROTO_RESERVED);
    tick(&r);
    fw_get_counters(&r.fw, &counters);
    CHECK(counters.bad_ctrl == 1);
    CHECK(fw_failsafe(&r.fw));
}

void test_fw_speed_from_encoder(void)
{
    robot_t r;
    start(&r, 1, 250);
    hal_host_set_encoders(&r.hal, 1000, -1000);
    tick(&r);                                   /* first reading: no speed yet */
    CHECK(fw_measured_mm_s(&r.fw, HAL_LEFT) == 0.0f);
    hal_host_set_encoders(&r.hal, 1020, -1010);
    tick(&r);
    /* 20 counts in 10 ms */
    CHECK_NEAR(fw_measured_mm_s(&r.fw, HAL_LEFT), 20 * FW_MM_PER_COUNT / 0.01, 1e-3);
    CHECK_NEAR(fw_measured_mm_s(&r.fw, HAL_RIGHT), -10 * FW_MM_PER_COUNT / 0.01, 1e-3);
}

void test_fw_pi_drives_toward_reference(void)
{
    robot_t r;
    int k, first_duty, later_duty;
    start(&r, 1, 250);
    send_drive(&r, 1, 100, -100);
    tick(&r);
    first_duty = fw_duty_pct(&r.fw, HAL_LEFT);
    CHECK(first_duty > 0);
    CHECK(fw_duty_pct(&r.fw, HAL_RIGHT) == -first_duty);
    /* Wheel held still: the integral keeps raising the duty (static friction). */
    for (k = 0; k < 10; k++)
        tick(&r);
    later_duty = fw_duty_pct(&r.fw, HAL_LEFT);
    CHECK(later_duty > first_duty);
    CHECK(later_duty <= HAL_DUTY_MAX_PCT);
}

void test_fw_instances_independent(void)
{
    robot_t a, b;
    start(&a, 1, 250);
    start(&b, 2, 250);
    send_drive(&a, 1, 60, 60);
    send_drive(&b, 1, 60, 60);                  /* b hears a's frame */
    tick(&a);
    tick(&b);
    CHECK_NEAR(fw_ref_mm_s(&a.fw, HAL_LEFT), 60.0, 1e-6);
    CHECK(fw_ref_mm_s(&b.fw, HAL_LEFT) == 0.0f);
    CHECK(!fw_failsafe(&a.fw) && fw_failsafe(&b.fw));
}

void test_fw_clock_wrap(void)
{
    robot_t r;
    start(&r, 1, 250);
    hal_host_set_clock_ms(&r.hal, 0xFFFFFFF0u);
    send_drive(&r, 1, 10, 10);
    hal_host_set_clock_ms(&r.hal, 100);         /* wrapped: 116 ms later */
    tick(&r);
    CHECK(!fw_failsafe(&r.fw));
}

void test_fw_feed_reports_all_entries(void)
{
    robot_t r;
    uint8_t buf[TEST_FRAME_MAX_BYTES];
    fw_command_t out[4];
    proto_entry_t entries[3] = {{4, 0, 10, 20}, {1, PROTO_CTRL_CM_PER_S, 30, -40}, {9, PROTO_STOP, 0, 0}};
    size_t n, got;
    fw_counters_t counters;
    start(&r, 1, 250);
    n = make_frame(buf, 42, entries, 3);
    got = fw_feed(&r.fw, buf, n, out, 2);
    CHECK(got == 2);
    CHECK(out[0].id == 4 && out[0].seq == 42 && out[0].vl_mm_s == 10 && out[0].vr_mm_s == 20);
    CHECK(out[1].id == 1 && out[1].vl_mm_s == 300 && out[1].vr_mm_s == -400 && out[1].mode == PROTO_DRIVE);
    fw_get_counters(&r.fw, &counters);
    CHECK(counters.feed_overflow == 1);
    CHECK(counters.commands_ok == 1);
    tick(&r);
    CHECK_NEAR(fw_ref_mm_s(&r.fw, HAL_LEFT), 300.0, 1e-6);
}

void test_fw_poll_serial_reads_hal(void)
{
    robot_t r;
    uint8_t buf[TEST_FRAME_MAX_BYTES];
    size_t n;
    start(&r, 1, 250);
    n = make_drive_frame(buf, 0, 1, 70, 70);
    CHECK(hal_host_serial_push(&r.hal, buf, (unsigned)n) == n);
    fw_poll_serial(&r.fw);
    tick(&r);
    CHECK_NEAR(fw_ref_mm_s(&r.fw, HAL_RIGHT), 70.0, 1e-6);
}

void test_fw_idle_line_closes_open_frame(void)
{
    robot_t r;
    uint8_t buf[2 * TEST_FRAME_MAX_BYTES];
    proto_entry_t entries[4] = {{1, 0, 1, 1}, {2, 0, 2, 2}, {3, 0, 3, 3}, {4, 0, 4, 4}};
    size_t n;
    fw_counters_t counters;
    start(&r, 1, 250);
    make_frame(buf, 1, entries, 4);
    n = 10;
    n += make_drive_frame(buf + n, 2, 1, 80, 80);
    CHECK(hal_host_serial_push(&r.hal, buf, (unsigned)n) == n);
    fw_poll_serial(&r.fw);
    tick(&r);
    fw_poll_serial(&r.fw);
    CHECK(fw_ref_mm_s(&r.fw, HAL_LEFT) == 0.0f);   /* still held by the open frame */
    tick(&r);
    fw_poll_serial(&r.fw);                          /* a whole tick of silence: closed */
    tick(&r);
    CHECK_NEAR(fw_ref_mm_s(&r.fw, HAL_LEFT), 80.0, 1e-6);
    fw_get_counters(&r.fw, &counters);
    CHECK(counters.truncated == 1);
}
