"""Shared fixtures: Zenoh pinned to loopback with multicast scouting off, on free ports.

The test run keeps its caches (vision's colour tables) in a folder of its own, so it
neither fills the user's cache with test thresholds nor depends on what is there.

Every test is in exactly one group (tests/README.md): ``integration`` (starts processes,
Zenoh sessions or ptys), ``benchmark`` (exercises a benchmark), else ``unit``. The groups
come from the tables below, or from a marker the test carries itself.
"""
from __future__ import annotations

import os
import shutil
import socket
import tempfile
from pathlib import Path

import pytest

_CACHE = tempfile.mkdtemp(prefix="fieldnav-test-cache-")
os.environ["XDG_CACHE_HOME"] = _CACHE      # before anything builds a table; subprocesses inherit it


def pytest_unconfigure(config):
    shutil.rmtree(_CACHE, ignore_errors=True)

from fieldnav.core.bus import BusOptions

GROUPS = ("unit", "integration", "benchmark")
ALL = "*"

# file -> the tests that start processes, Zenoh sessions or ptys (ALL: every test in the file).
INTEGRATION: dict[str, object] = {
    "test_live_loop.py": ALL,
    "test_fusion.py": {"test_robots_crossing_the_seam_keep_their_ids_and_a_continuous_pose",
                       "test_up_print_shows_the_per_camera_keys"},
    "test_supervision.py": ALL,
    "test_status.py": ALL,
    "test_console.py": ALL,                       # the demo and the console in a headless Chromium
    "test_device_control.py": ALL,                # field-emu and radio answering the operator's controls, on ptys
    "test_cli_errors.py": ALL,                    # runs fieldnav commands as subprocesses
    "test_firmware_c.py": ALL,                    # compiles and runs the C unit tests with gcc
    "test_radio_scheduler.py": {"test_live_radio_sends_exit_as_a_pair_that_ends_the_emulated_robot"},
    "test_bus.py": {"test_good_messages_arrive_and_bad_ones_are_counted", "test_session_closes_without_hanging",
                    "test_frames_decode_in_place_as_views_and_publishers_know_their_audience"},
    "test_camera_service.py": {"test_camera_service_plays_a_file_once_at_its_rate_and_ends_with_end_of_file",
                               "test_camera_service_loops_a_file_with_loop",
                               "test_camera_service_is_stopped_started_and_switched_from_the_bus",
                               "test_a_missing_file_is_named_at_start"},
    "test_inline_vision.py": {"test_a_camera_with_vision_inline_publishes_poses_and_still_its_frames"},
    "test_vision_robust.py": {"test_a_subscriber_sees_where_the_scale_came_from_and_how_sure_it_is"},
    "test_planner_service.py": {"test_planner_follows_poses_and_takes_parameter_changes_live"},
    "test_vision_calibration.py": {
        "test_vision_service_reloads_a_changed_config_and_keeps_the_old_one_on_a_broken_file"},
    "test_lockstep.py": {"test_pipelined_vision_gives_the_same_run_as_inline",
                         "test_vision_stays_inline_where_a_fork_is_unsafe",
                         "test_ctrl_c_ends_a_run_of_all_scenarios_cleanly"},
    "test_control_plane.py": {"test_planner_set_changes_the_commands_and_refuses_bad_changes",
                              "test_halt_stops_at_once_and_holds_until_resumed",
                              "test_a_goal_request_redirects_the_robot", "test_vision_set_changes_thresholds",
                              "test_planner_set_without_a_planner_says_so",
                              "test_the_radio_stops_a_halted_robot_and_refuses_its_drive_commands"},
    "test_experiments.py": {"test_report_has_a_row_per_scenario_and_links_its_images"},  # every scenario, end to end
    "test_bad_values.py": {"test_radio_drops_nan_and_huge_commands_and_keeps_sending_good_ones",
                           "test_planner_survives_a_pose_at_1e300_and_plans_the_next_one",
                           "test_field_emu_survives_a_nan_truth_and_ignores_one_from_the_future",
                           "test_future_stamps_are_dropped_by_the_receiver_s_clock"},
    "test_security.py": {"test_strangers_cannot_connect", "test_only_the_table_s_publisher_gets_through",
                         "test_a_stolen_certificate_with_another_role_s_password_is_nobody",
                         "test_a_role_hears_only_what_the_table_lets_it_subscribe",
                         "test_only_the_operator_s_params_query_is_answered",
                         "test_only_the_operator_starts_stops_and_switches_devices",
                         "test_secured_demo_reaches_the_goal_while_vision_s_credentials_try_to_drive"},
    "test_netns.py": ALL,
    "test_records.py": {"test_a_file_that_is_not_a_recording_is_named", "test_a_live_recording_has_every_channel_at_its_rate",
                        "test_replay_into_a_bare_router_gives_the_recorded_bytes", "test_replay_restamps_to_now",
                        "test_a_run_folder_from_a_recording", "test_foxglove_bridge_advertises_its_channels",
                        "test_the_demo_records_run_mcap_and_its_run_folder_can_be_made_again"},
    "test_team_lockstep.py": {"test_eleven_robots_swap_across_the_circle_with_hybrid_through_vision",
                              "test_eight_robots_swap_across_the_circle_with_hybrid_through_vision_seed_0",
                              "test_the_live_team_scene_with_hybrid_and_perfect_perception"},
    "test_team.py": {"test_a_large_team_gets_through_seen_by_vision",
                     "test_eleven_robots_swap_across_the_circle_with_perfect_perception",
                     "test_the_live_team_demo_brings_every_robot_home_without_touching",
                     "test_the_report_has_a_row_for_every_team_scene_and_the_chase"},
}

# file -> the tests that time something or run a `fieldnav bench` command.
BENCHMARK: dict[str, object] = {
    "test_bench.py": ALL,
    "test_latency_bench.py": {"test_bench_loop_prints_every_hop_for_each_configuration"},
    "test_lockstep.py": {"test_lockstep_benchmark_prints_its_figures"},
}


def _listed(table: dict[str, object], item: pytest.Item) -> bool:
    names = table.get(Path(str(item.fspath)).name)
    return names == ALL or (names is not None and item.originalname in names)


def pytest_collection_modifyitems(config, items):
    for item in items:
        if any(item.get_closest_marker(group) for group in GROUPS):
            continue
        if _listed(BENCHMARK, item):
            item.add_marker(pytest.mark.benchmark)
        elif _listed(INTEGRATION, item):
            item.add_marker(pytest.mark.integration)
        else:
            item.add_marker(pytest.mark.unit)


def _free_port() -> int:
    """A TCP port on loopback that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(name="free_port", scope="session")
def free_port_fixture():
    """Call it for each port a test needs: ``endpoint = f"tcp/127.0.0.1:{free_port()}"``."""
    return _free_port


@pytest.fixture
def loopback_endpoint(free_port) -> str:
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def router_options(loopback_endpoint) -> BusOptions:
    return BusOptions(listen=[loopback_endpoint], mode="router")


@pytest.fixture
def client_options(loopback_endpoint) -> BusOptions:
    return BusOptions(connect=[loopback_endpoint], mode="client")
