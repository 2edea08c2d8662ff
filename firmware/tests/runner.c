/* Runs every test function in the list and prints "N passed, N failed" last. */
#include <stdio.h>
#include "check.h"
#include "tests.h"

int check_failures_in_test;

#define TEST(name) { #name, name }
static const struct { const char *name; void (*run)(void); } all_tests[] = {
    TEST(test_crc_check_value),
    TEST(test_valid_frame_accepted),
    TEST(test_cm_per_s_unit),
    TEST(test_bad_crc_rejected_then_next_accepted),
    TEST(test_bad_lengths_rejected),
    TEST(test_len_gives_entry_count),
    TEST(test_every_single_bit_flip_rejected),
    TEST(test_corrupted_len_costs_one_frame),
    TEST(test_frame_hidden_in_false_start_found),
    TEST(test_garbage_counted_as_skipped),
    TEST(test_start_byte_needs_sync),
    TEST(test_concatenated_frames_all_accepted),
    TEST(test_truncated_frame_then_valid_frame),
    TEST(test_flush_releases_swallowed_frame),
    TEST(test_pi_proportional),
    TEST(test_pi_integral_accumulates),
    TEST(test_pi_output_saturates),
    TEST(test_pi_anti_windup_leaves_saturation_at_once),
    TEST(test_fw_starts_in_failsafe),
    TEST(test_fw_command_sets_references),
    TEST(test_fw_failsafe_at_timeout),
    TEST(test_fw_failsafe_configurable_timeout),
    TEST(test_fw_failsafe_resets_integrators),
    TEST(test_fw_frame_for_others_does_not_refresh),
    TEST(test_fw_stop_zeroes_wheels),
    TEST(test_fw_exit_stops_program),
    TEST(test_fw_single_exit_only_stops_wheels),
    TEST(test_fw_exit_pair_needs_consecutive_seq),
    TEST(test_fw_exit_pair_needs_100_ms),
    TEST(test_fw_exit_pair_broken_by_other_command),
    TEST(test_fw_reserved_mode_ignored),
    TEST(test_fw_speed_from_encoder),
    TEST(test_fw_pi_drives_toward_reference),
    TEST(test_fw_instances_independent),
    TEST(test_fw_clock_wrap),
    TEST(test_fw_feed_reports_all_entries),
    TEST(test_fw_poll_serial_reads_hal),
    TEST(test_fw_idle_line_closes_open_frame),
};

int main(void)
{
    unsigned i, passed = 0, failed = 0;
    for (i = 0; i < sizeof all_tests / sizeof all_tests[0]; i++) {
        check_failures_in_test = 0;
        all_tests[i].run();
        if (check_failures_in_test == 0) {
            passed++;
            printf("ok   %s\n", all_tests[i].name);
        } else {
            failed++;
            printf("FAIL %s\n", all_tests[i].name);
        }
    }
    printf("%u passed, %u failed\n", passed, failed);
    return failed == 0 ? 0 : 1;
}
