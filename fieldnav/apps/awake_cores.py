"""Cores kept out of idle while the loop runs (topology: ``keep_cores_awake = true``).

A core with nothing to run halts. Waking it for the next hop's thread costs much more
on a virtual machine, where the host must schedule the halted virtual CPU again, than
the hop's own work, and every frame wakes threads in four processes one after another:
at 10 fps, after 100 ms of idle, the two Zenoh hops' p99 were 1.7 and 2.3 ms against
0.75 and 0.8 ms at 60 fps on the same code (docs/latency.md).

The launcher therefore runs one poller per core it may use: a process pinned to that
core under Linux's SCHED_IDLE policy, which runs only when nothing else wants the core
and gives it up at once, so the core never halts and the loop's threads find it awake.
This is the user-space form of the kernel's ``idle=poll``: it costs power (each core
shows busy), not time for anything else. Bare metal with a cpuidle driver can get the
same from a PM QoS request (/dev/cpu_dma_latency held at 0); that is not done here.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys

STOP_TIMEOUT_S = 2.0

# Spins until SIGTERM; the default SIGTERM action ends it without a traceback.
_POLLER = "while True: pass"


def _poller_setup(cpu: int):
    def run() -> None:
        import ctypes
        try:   # die with the launcher (Linux's PR_SET_PDEATHSIG), in a process group of its own
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)
        except OSError:
            pass
        os.setpgrp()
        os.sched_setaffinity(0, {cpu})
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    return run


class AwakeCores:
    """One SCHED_IDLE poller per core this process may run on, from start() to stop()."""

    def __init__(self) -> None:
        self.pollers: list[subprocess.Popen] = []

    def start(self) -> int:
        """Starts the pollers; the number of cores kept awake."""
        for cpu in sorted(os.sched_getaffinity(0)):
            self.pollers.append(subprocess.Popen([sys.executable, "-S", "-c", _POLLER], stdin=subprocess.DEVNULL,
                                                 preexec_fn=_poller_setup(cpu)))
        return len(self.pollers)

    def stop(self) -> None:
        for poller in self.pollers:
            if poller.poll() is None:
                poller.terminate()
        for poller in self.pollers:
            try:
                poller.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                poller.kill()
                poller.wait()
        self.pollers.clear()
