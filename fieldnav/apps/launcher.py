"""``fieldnav up``: start the processes of a topology, watch them, stop them all cleanly.

Children run in their own process group with a parent-death signal, so neither a
Ctrl-C nor a killed launcher leaves orphans. Each child's output is prefixed with
its label and copied to ``<run_dir>/logs/<label>.log`` (a new run folder each run).

A child that exits is restarted by its ``restart`` policy (topology field: "always",
"on-failure" (the default) or "never"), after a back-off doubling from 0.5 s to 8 s,
at most ``max_restarts`` times in a row. What `up` supervises, it publishes on
``up/<host>/status`` once a second for ``fieldnav status``.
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
from datetime import datetime
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from fieldnav.apps.awake_cores import AwakeCores
from fieldnav.core.bus import ENV_HOST, ENV_LABEL, ENV_ROLE, Bus, BusOptions
from fieldnav.core.keys import check_namespace
from fieldnav.apps.keys import ensure_topology_keys
from fieldnav.core.lifecycle import stop_event_on_signals
from fieldnav.core.messages import LauncherStatus, ProcessState
from fieldnav.core.processes import KINDS, command_line
from fieldnav.core.topics import LAUNCHER, topic_of
from fieldnav.core.topology import Process, Topology, TopologyError, load_topology

STOP_GRACE_S = 5.0          # a child gets this long after SIGTERM before SIGKILL
ROUTER_READY_TIMEOUT_S = 10.0
WATCH_PERIOD_S = 0.1
RESTART_BACKOFF_S = 0.5     # before the first restart of a process; doubles with each restart in a row
RESTART_BACKOFF_MAX_S = 8.0
STABLE_RUN_S = 30.0         # a process that ran this long before exiting starts its restart count anew
STATUS_PERIOD_S = 1.0       # how often `up` publishes up/<host>/status

_PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """Runs in the child before exec: SIGTERM it if the launcher dies (Linux)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass
    os.setpgrp()


def _before_exec(realtime_priority: int) -> Callable[[], None]:
    """What the child does before exec: die with the launcher, and take its real-time
    priority if it has one (inherited by every thread it starts; refused without
    CAP_SYS_NICE, which the launcher then reports)."""
    def run() -> None:
        _die_with_parent()
        if realtime_priority:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(realtime_priority))
            except OSError:
                pass
    return run


def runs_realtime(pid: int) -> bool:
    try:
        return os.sched_getscheduler(pid) == os.SCHED_FIFO
    except OSError:     # gone already: its exit is reported on its own
        return True


def endpoint_host_port(endpoint: str) -> tuple[str, int]:
    """('127.0.0.1', 7447) from 'tcp/127.0.0.1:7447'."""
    try:
        proto, address = endpoint.split("/", 1)
        host, port = address.rsplit(":", 1)
        return host.strip("[]"), int(port)
    except ValueError:
        raise TopologyError(f"router endpoint {endpoint!r} is not of the form tcp/HOST:PORT") from None


def port_in_use(host: str, port: int) -> bool:
    """Whether something already accepts connections on host:port."""
    try:
        with socket.create_connection((host, port), timeout=0.5):
            return True
    except OSError:
        return False


def wait_for_port(host: str, port: int, timeout_s: float, alive: subprocess.Popen | None = None) -> bool:
    """Whether host:port accepts connections within timeout_s (False at once if ``alive`` exits)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if alive is not None and alive.poll() is not None:
            return False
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
    reported: bool = False        # its exit was handled (or expected, during shutdown)
    restarts: int = 0             # restarts in a row (reset once it has run STABLE_RUN_S)
    restarts_total: int = 0
    started_at: float = 0.0       # time.monotonic() of the current start
    restart_at: float | None = None   # when a scheduled restart is due
    last_exit_code: int | None = None
    last_line: str = ""           # its latest output line, for the status's last error
    last_error: str = ""

    @property
    def running(self) -> bool:
        return self.popen.poll() is None


class PortTaken(RuntimeError):
    """The router's port already has a listener: another router, or another `fieldnav up`."""


def backoff_s(restart: int) -> float:
    """Seconds before restart number ``restart`` (1, 2, ...): doubling from RESTART_BACKOFF_S."""
    return min(RESTART_BACKOFF_MAX_S, RESTART_BACKOFF_S * 2 ** (restart - 1))


def should_restart(policy: str, code: int) -> bool:
    return policy == "always" or (policy == "on-failure" and code != 0)


class Launcher:
    """Starts a topology's processes; with ``supervise``, restarts those that exit by their
    ``restart`` policy; with ``status``, publishes what it supervises on ``up/<host>/status``."""

    def __init__(self, topology: Topology, run_dir: Path, host: str | None = None,
                 echo: bool = True, extra_env: dict | None = None, *,
                 supervise: bool = False, status: bool = False) -> None:
        self.topology = topology
        self.run_dir = run_dir
        self.host = host
        self.echo = echo
        self.supervise = supervise
        self.publish_status = status
        self.env = {**os.environ, "PYTHONUNBUFFERED": "1", **(extra_env or {})}
        self.children: list[Child] = []
        self.failures: list[str] = []
        self.awake_cores = AwakeCores()
        self._pump_threads: list[threading.Thread] = []
        self._keys = {}                      # label -> the keys it publishes, from the topic table
        for key, label, _rate in topology.topics():
            self._keys.setdefault(label, []).append(key)
        self._bus: Bus | None = None
        self._status_pub = None
        self._next_status = 0.0
        self._stopping = False
        self._said_not_realtime = False

    def _say(self, text: str) -> None:
        print(f"[up] {text}", file=sys.stderr, flush=True)

    def _pump(self, child: Child, popen: subprocess.Popen) -> None:
        label = child.process.label
        with child.log_path.open("ab") as log_file:
            for line in iter(popen.stdout.readline, b""):
                log_file.write(line)
                log_file.flush()
                text = line.decode(errors="replace")
                if text.strip():
                    child.last_line = text.strip()
                if self.echo:
                    sys.stderr.write(f"[{label}] {text}")
                    sys.stderr.flush()

    def _spawn(self, process: Process, log_path: Path) -> subprocess.Popen:
        argv = command_line(self.topology, process, self.run_dir)
        env = {**self.env, ENV_ROLE: KINDS[process.service].role, ENV_LABEL: process.label, ENV_HOST: process.host}
        popen = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                 stdin=subprocess.DEVNULL, env=env, preexec_fn=_before_exec(process.realtime_priority))
        if process.realtime_priority and not runs_realtime(popen.pid) and not self._said_not_realtime:
            self._said_not_realtime = True
            self._say(f"realtime_priority not applied ({process.label} and any other): SCHED_FIFO needs "
                      f"CAP_SYS_NICE (root, or `setcap cap_sys_nice+ep` on the Python binary); "
                      f"running at ordinary priority")
        return popen

    def _watch_output(self, child: Child) -> None:
        thread = threading.Thread(target=self._pump, args=(child, child.popen), daemon=True)
        thread.start()
        self._pump_threads.append(thread)

    def start(self) -> None:
        (self.run_dir / "logs").mkdir(parents=True, exist_ok=True)
        ensure_topology_keys(self.topology)
        if self.topology.keep_cores_awake:
            self._say(f"keeping {self.awake_cores.start()} cores awake (an idle-priority poller on each; "
                      f"docs/latency.md)")
        for process in self.topology.processes_for(self.host):
            router_at = None
            if process.service == "router":
                router_at = endpoint_host_port(process.options.get("listen", self.topology.router))
                if port_in_use(*router_at):
                    # Otherwise every process would talk through whoever holds it, silently.
                    raise PortTaken(f"{router_at[0]}:{router_at[1]} is already in use (another router or "
                                    f"`fieldnav up`?); stop it, or give this one another port with --listen")
            log_path = self.run_dir / "logs" / f"{process.label.replace(':', '-')}.log"
            log_path.write_bytes(b"")
            child = Child(process, command_line(self.topology, process, self.run_dir),
                          self._spawn(process, log_path), log_path, started_at=time.monotonic())
            self.children.append(child)
            self._watch_output(child)
            if router_at is not None:
                if not wait_for_port(*router_at, ROUTER_READY_TIMEOUT_S, alive=child.popen):
                    self.failures.append(f"router did not open {router_at[0]}:{router_at[1]} within "
                                         f"{ROUTER_READY_TIMEOUT_S:g} s" if child.running else
                                         f"router exited with code {child.popen.returncode} before opening "
                                         f"{router_at[0]}:{router_at[1]} (log: {log_path})")
                    raise RuntimeError(self.failures[-1])
        if self.publish_status:
            self._open_status_bus()

    def _open_status_bus(self) -> None:
        host = self.host or next(iter(self.topology.hosts), "local")
        try:
            security = self.topology.security
            self._bus = Bus(f"launcher:{host}", BusOptions(connect=[self.topology.router], mode="client",
                                                           namespace=self.topology.namespace,
                                                           role=LAUNCHER if security else None,
                                                           keys_dir=str(security.keys) if security else None),
                            label=f"up:{host}", host=host).__enter__()
            self._status_pub = self._bus.publisher(self._bus.keys.of("up_status", host=host))
        except RuntimeError as exc:   # supervision goes on without a status topic
            self._say(f"no status topic: {exc}")
            self._bus = None

    def _publish_status(self) -> None:
        now = time.monotonic()
        if self._status_pub is None or now < self._next_status:
            return
        self._next_status = now + STATUS_PERIOD_S
        host = self.host or next(iter(self.topology.hosts), "local")
        states = [ProcessState(label=c.process.label, role=KINDS[c.process.service].role, host=c.process.host,
                               pid=c.popen.pid, running=c.running, restarts=c.restarts_total,
                               last_exit_code=c.last_exit_code, last_error=c.last_error,
                               keys=self._keys.get(c.process.label, []))
                  for c in self.children]
        try:
            self._status_pub.put(LauncherStatus(seq=self._status_pub.next_seq(), stamp_ns=time.time_ns(), host=host,
                                                topology=self.topology.name, processes=states))
        except Exception as exc:  # zenoh.ZError: a router gone for a moment must not stop supervision
            self._say(f"status not published: {exc}")

    def _restart(self, child: Child) -> None:
        child.restart_at = None
        with child.log_path.open("ab") as log_file:
            log_file.write(f"--- [up] restart {child.restarts} ---\n".encode())
        child.popen = self._spawn(child.process, child.log_path)
        child.started_at = time.monotonic()
        child.reported = False
        self._watch_output(child)

    def check(self) -> list[str]:
        """Handles children that exited since the last check: schedules their restart by their
        policy (``supervise``), starts those that are due; returns the labels of children that
        exited and will not be restarted (each once)."""
        exited = []
        now = time.monotonic()
        for child in self.children:
            if self._stopping:
                break
            if child.restart_at is not None:
                if now >= child.restart_at:
                    self._restart(child)
                continue
            code = child.popen.poll()
            if code is None or child.reported:
                continue
            child.reported = True
            child.last_exit_code = code
            if code != 0:
                child.last_error = child.last_line
            label = child.process.label
            self.failures.append(f"{label} exited unexpectedly with code {code} (log: {child.log_path})")
            if now - child.started_at >= STABLE_RUN_S:
                child.restarts = 0    # it had been running fine: a new failure, not the same one again
            policy, limit = child.process.restart, child.process.max_restarts
            if self.supervise and should_restart(policy, code) and child.restarts < limit:
                child.restarts += 1
                child.restarts_total += 1
                delay = backoff_s(child.restarts)
                child.restart_at = now + delay
                self._say(f"{label} exited unexpectedly with code {code}; "
                          f"restart {child.restarts} of {limit} in {delay:g} s")
                continue
            if not self.supervise:
                why = ""
            elif not should_restart(policy, code):
                why = f"; not restarting it (restart = \"{policy}\")"
            else:
                why = f"; not restarting it again: {limit} restarts in a row (max_restarts = {limit})"
            self._say(f"{label} exited unexpectedly with code {code}{why} (log: {child.log_path})")
            exited.append(label)
        self._publish_status()
        return exited

    def stop(self) -> None:
        """SIGTERM every child (in reverse start order), SIGKILL what is left after the grace time."""
        self._stopping = True
        for child in self.children:
            child.reported = True  # an exit during shutdown is not unexpected
            child.restart_at = None
        if self._bus is not None:
            self._bus.close()      # before the router goes
            self._bus = self._status_pub = None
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
        self.awake_cores.stop()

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
    """The topology with the command line's --connect, --listen and --ns applied.

    --connect alone means the router runs elsewhere: this launcher starts none (it would
    listen where the processes are told to connect, and serve them instead of that one).
    """
    changes = {}
    processes = topology.processes
    if connect:
        endpoint_host_port(connect)  # a clear error for a malformed endpoint
        changes["router"] = connect
        if not listen:
            processes = tuple(p for p in processes if p.service != "router")
    try:
        changes["namespace"] = check_namespace(topology.namespace if namespace is None else namespace)
    except ValueError as exc:
        raise TopologyError(f"--ns: {exc}" if namespace is not None else f"{topology.source}: namespace: {exc}") \
            from None
    if listen:
        endpoint_host_port(listen)
        processes = tuple(dataclasses.replace(p, options={**p.options, "listen": listen})
                          if p.service == "router" else p for p in processes)
    changes["processes"] = processes
    return dataclasses.replace(topology, **changes)


def read_topology(path: str) -> Topology:
    """load_topology, with a file that is no TOML text (a folder, a binary) as a TopologyError."""
    if Path(path).is_dir():
        raise TopologyError(f"{path}: is a folder, not a topology file (e.g. deploy/demo.toml)")
    try:
        return load_topology(path)
    except UnicodeDecodeError:
        raise TopologyError(f"{path}: not a text file (a topology is TOML text)") from None
    except OSError as exc:
        raise TopologyError(f"{path}: cannot read it: {exc.strerror or exc}") from None


def default_run_dir(kind: str, name: str) -> Path:
    """runs/<kind>-<name>-<date-time>: a new folder each run, as the demo's."""
    return Path(f"runs/{kind}-{name}-{datetime.now():%Y%m%d-%H%M%S}").resolve()


def print_plan(topology: Topology, host: str | None, run_dir: Path) -> None:
    print(f"topology {topology.name} ({topology.source}), processes connect to {topology.router}, "
          f"namespace {topology.namespace or '(none)'}")
    if topology.keep_cores_awake:
        print("keep_cores_awake: an idle-priority poller on each of this machine's cores while it runs")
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
    parser.add_argument("--out", "--run-dir", dest="out", metavar="DIR",
                        help="run folder for logs and serial links (default: runs/up-<name>-<date-time>)")
    parser.add_argument("--print", action="store_true", dest="print_only",
                        help="print the processes and topics, start nothing")
    parser.add_argument("--quiet", action="store_true", help="do not echo the children's output")
    parser.add_argument("--connect", metavar="ENDPOINT",
                        help="the router's endpoint as the processes reach it (overrides the topology's router; "
                             "no router is started here unless --listen is given too)")
    parser.add_argument("--listen", metavar="ENDPOINT",
                        help="where this host's router listens (overrides its listen = ...)")
    parser.add_argument("--ns", metavar="NAME", help="namespace for every key (overrides the topology's)")
    args = parser.parse_args(argv)
    try:
        topology = with_overrides(read_topology(args.topology), args.connect, args.listen, args.ns)
    except TopologyError as exc:
        print(f"fieldnav up: {exc}", file=sys.stderr)
        return 2
    if args.host is not None and args.host not in topology.hosts:
        print(f"fieldnav up: {args.topology}: no host named {args.host!r} (hosts: {', '.join(topology.hosts)})",
              file=sys.stderr)
        return 2
    run_dir = Path(args.out).resolve() if args.out else default_run_dir("up", topology.name)
    if args.print_only:
        print_plan(topology, args.host, run_dir)
        return 0
    stop = stop_event_on_signals()
    launcher = Launcher(topology, run_dir, args.host, echo=not args.quiet, supervise=True, status=True)
    try:
        launcher.start()
        launcher._say(f"{len(launcher.children)} processes running; logs in {run_dir / 'logs'}; Ctrl-C stops them")
        while not stop.is_set():
            launcher.check()
            stop.wait(WATCH_PERIOD_S)
    except PortTaken as exc:
        print(f"fieldnav up: {exc}", file=sys.stderr)
        return 1
    except RuntimeError as exc:
        print(f"fieldnav up: {exc}", file=sys.stderr)
    finally:
        launcher.stop()
    launcher._say("all processes stopped")
    return 1 if launcher.failures else 0
