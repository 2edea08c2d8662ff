"""Shared fixtures: Zenoh pinned to loopback with multicast scouting off, on free ports.

The test run keeps its caches (vision's colour tables) in a folder of its own, so it
neither fills the user's cache with test thresholds nor depends on what is there.
"""
from __future__ import annotations

import os
import shutil
import socket
import tempfile

import pytest

_CACHE = tempfile.mkdtemp(prefix="fieldnav-test-cache-")
os.environ["XDG_CACHE_HOME"] = _CACHE      # before anything builds a table; subprocesses inherit it


def pytest_unconfigure(config):
    shutil.rmtree(_CACHE, ignore_errors=True)

from fieldnav.core.bus import BusOptions


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def loopback_endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def router_options(loopback_endpoint) -> BusOptions:
    return BusOptions(listen=[loopback_endpoint], mode="router")


@pytest.fixture
def client_options(loopback_endpoint) -> BusOptions:
    return BusOptions(connect=[loopback_endpoint], mode="client")
