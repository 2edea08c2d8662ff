"""Shared fixtures: Zenoh pinned to loopback with multicast scouting off, on free ports."""
from __future__ import annotations

import socket

import pytest

from fieldnav.bus import BusOptions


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
