"""``fieldnav up``: start the processes of a topology, watch them, stop them all cleanly.

Children run in their own process group with a parent-death signal, so neither a
Ctrl-C nor a killed launcher leaves orphans. Each child's output is prefixed with
its label and copied to ``<run_dir>/logs/<label>.log``.
"""
from __future__ import annotations

import argparse
import ctypes
import dataclasses
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from fieldnav.apps.keys import ensure_topology_keys
from fieldnav.core.lifecycle import stop_event_on_signals
from fieldnav.core.processes import command_line
from fieldnav.core.topics import topic_of
from fieldnav.core.topology import Process, Topology, TopologyError, load_topology

STOP_GRACE_S = 5.0          # a child gets this long after SIGTERM before SIGKILL
ROUTER_READY_TIMEOUT_S = 10.0
WATCH_PERIOD_S = 0.1

_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """Runs in the child before exec: SIGTERM it if the launcher dies (Linux)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass
    os.setpgrp()


def endpoint_host_port(endpoint: str) -> tuple[str, int]:
    """('127.0.0.1', 7447) from 'tcp/127.0.0.1:7447'."""
    try:
        proto, address = endpoint.split("/", 1)
        host, port = address.rsplit(":", 1)
        return host.strip("[]"), int(port)
    except ValueError:
        raise TopologyError(f"router endpoint {endpoint!r} is not of the form tcp/HOST:PORT") from None


def wait_for_port(host: str, port: int, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with socket.create_connection((host, port), timeout=0.2):
                return True
        except OSError:
            time.sleep(0.05)
    return False


@dataclass
class Child:
    process: Process
    argv: list[str]
    popen: subprocess.Popen
    log_path: Path
    reported: bool = False        # its exit was reported (or expected, during shutdown)


class Launcher:
    def __init__(self, topology: Topology, run_dir: Path, host: str | None = None,
                 echo: bool = True, extra_env: dict | None = None) -> None:
        self.topology = topology
        self.run_dir = run_dir
        self.host = host
        self.echo = echo
        self.env = {**os.environ, "PYTHONUNBUFFERED": "1", **(extra_env or {})}
        self.children: list[Child] = []
        self.failures: list[str] = []
        self._pump_threads: list[threading.Thread] = []

    def _say(self, text: str) -> None:
        print(f"[up] {text}", file=sys.stderr, flush=True)

    def _pump(self, child: Child) -> None:
        label = child.process.label
        with child.log_path.open("wb") as log_file:
            for line in iter(child.popen.stdout.readline, b""):
                log_file.write(line)
                log_file.flush()
                if self.echo:
                    sys.stderr.write(f"[{label}] {line.decode(errors='replace')}")
                    sys.stderr.flush()

    def start(self) -> None:
        (self.run_dir / "logs").mkdir(parents=True, exist_ok=True)
        ensure_topology_keys(self.topology)
        for process in self.topology.processes_for(self.host):
            argv = command_line(self.topology, process, self.run_dir)
            log_path = self.run_dir / "logs" / f"{process.label.replace(':', '-')}.log"
            popen = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, env=self.env, preexec_fn=_die_with_parent)
            child = Child(process, argv, popen, log_path)
            self.children.append(child)
            thread = threading.Thread(target=self._pump, args=(child,), daemon=True)
            thread.start()
            self._pump_threads.append(thread)
            if process.service == "router":
                host, port = endpoint_host_port(process.options.get("listen", self.topology.router))
                if not wait_for_port(host, port, ROUTER_READY_TIMEOUT_S):
                    self.failures.append(f"router did not open {host}:{port} within {ROUTER_READY_TIMEOUT_S:g} s")
                    raise RuntimeError(self.failures[-1])

    def check(self) -> list[str]:
        """Labels of children that exited since the last check (each reported once)."""
        exited = []
        for child in self.children:
            code = child.popen.poll()
            if code is not None and not child.reported:
                child.reported = True
                message = f"{child.process.label} exited unexpectedly with code {code} (log: {child.log_path})"
                self.failures.append(message)
                self._say(message)
                exited.append(child.process.label)
        return exited

    def stop(self) -> None:
        """SIGTERM every child (in reverse start order), SIGKILL what is left after the grace time."""
        for child in self.children:
            child.reported = True  # an exit during shutdown is not unexpected
        for child in reversed(self.children):
            if child.popen.poll() is None:
                try:
                    os.killpg(child.popen.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + STOP_GRACE_S
        for child in reversed(self.children):
            remaining = max(0.0, deadline - time.monotonic())
            try:
                child.popen.wait(timeout=remaining)
            except subprocess.TimeoutExpired:
                self._say(f"{child.process.label} ignored SIGTERM for {STOP_GRACE_S:g} s; killing it")
                try:
                    os.killpg(child.popen.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                child.popen.wait()
        for thread in self._pump_threads:
            thread.join(timeout=1.0)

    def __enter__(self) -> "Launcher":
        try:
            self.start()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def with_overrides(topology: Topology, connect: str | None, listen: str | None, namespace: str | None) -> Topology:
    """The topology with the command line's --connect, --listen and --ns applied."""
    changes = {}
    if connect:
        endpoint_host_port(connect)  # a clear error for a malformed endpoint
        changes["router"] = connect
    if namespace is not None:
        changes["namespace"] = namespace
    if listen:
        endpoint_host_port(listen)
        changes["processes"] = tuple(
            dataclasses.replace(p, options={**p.options, "listen": listen}) if p.service == "router" else p
            for p in topology.processes)
    return dataclasses.replace(topology, **changes) if changes else topology


def print_plan(topology: Topology, host: str | None, run_dir: Path) -> None:
    print(f"topology {topology.name} ({topology.source}), router {topology.router}, "
          f"namespace {topology.namespace or '(none)'}")
    print("\nprocesses:")
    for p in topology.processes_for(host):
        print(f"  {p.label:<18} host={p.host:<10} {' '.join(command_line(topology, p, run_dir)[3:])}")
    print("\ntopics:")
    print(f"  {'key':<28} {'message':<16} {'publisher':<18} {'rate':<12} subscribers (roles)")
    for key, publisher, rate in topology.topics():
        topic = topic_of(key, topology.namespace)
        print(f"  {key:<28} {topic.message.__name__:<16} {publisher:<18} {rate:<12} {', '.join(topic.subscribers)}")


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fieldnav up", description="Start the processes of a topology file.")
    parser.add_argument("topology", help="topology file, e.g. deploy/demo.toml")
    parser.add_argument("--host", help="start only the processes of this host (default: all)")
    parser.add_argument("--run-dir", help="folder for logs and serial links (default: /tmp/fieldnav-<name>)")
    parser.add_argument("--print", action="store_true", dest="print_only",
                        help="print the processes and topics, start nothing")
    parser.add_argument("--quiet", action="store_true", help="do not echo the children's output")
    parser.add_argument("--connect", metavar="ENDPOINT",
                        help="the router's endpoint as the processes reach it (overrides the topology's router)")
    parser.add_argument("--listen", metavar="ENDPOINT",
                        help="where this host's router listens (overrides its listen = ...)")
    parser.add_argument("--ns", metavar="NAME", help="namespace for every key (overrides the topology's)")
    args = parser.parse_args(argv)
    try:
        topology = with_overrides(load_topology(args.topology), args.connect, args.listen, args.ns)
    except TopologyError as exc:
        print(f"fieldnav up: {exc}", file=sys.stderr)
        return 2
    if args.host is not None and args.host not in topology.hosts:
        print(f"fieldnav up: {args.topology}: no host named {args.host!r} (hosts: {', '.join(topology.hosts)})",
              file=sys.stderr)
        return 2
    run_dir = Path(args.run_dir or f"/tmp/fieldnav-{topology.name}")
    if args.print_only:
        print_plan(topology, args.host, run_dir)
        return 0
    stop = stop_event_on_signals()
    launcher = Launcher(topology, run_dir, args.host, echo=not args.quiet)
    try:
        launcher.start()
        launcher._say(f"{len(launcher.children)} processes running; Ctrl-C stops them")
        while not stop.is_set():
            launcher.check()
            stop.wait(WATCH_PERIOD_S)
    except RuntimeError as exc:
        print(f"fieldnav up: {exc}", file=sys.stderr)
    finally:
        launcher.stop()
        launcher._say("all processes stopped")
    return 1 if launcher.failures else 0
