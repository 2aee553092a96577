"""A throwaway Ray cluster on this machine: a head node and worker nodes joined by address.

Real Ray processes started with the ``ray`` command line, as on a cluster
(``ray start --head`` on one machine, ``ray start --address HEAD:PORT`` on
the others), only all on this machine: for trying ``muas campaign --executor
ray --address ...`` before pointing it at a real cluster, for the test that
kills a worker node mid-campaign, and for the throughput benchmark
(benchmarks/ray_cluster.py). The head offers no CPUs, so every run goes to
a worker node. Ray chooses the address it advertises itself (the machine's
primary interface); nothing here listens beyond what Ray opens.

Needs Ray (``pip install 'muas[cluster]'``); nothing is started at import.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType

from muas.errors import MuasInputError

_START_TIMEOUT_S = 120.0
_OBJECT_STORE_BYTES = 100_000_000  # small: runs return one row each
_HEALTH_CHECK = '{"health_check_period_ms": 500, "health_check_failure_threshold": 4}'
"""Health checks every 0.5 s, a node dead after 4 missed (Ray: 3 s, 5): the head is local."""


def _ray_command() -> str:
    """The ``ray`` executable of this interpreter's environment."""
    beside = Path(sys.executable).with_name("ray")
    found = str(beside) if beside.exists() else shutil.which("ray")
    if found is None:
        raise MuasInputError("Ray's command line is not installed: pip install 'muas[cluster]'")
    return found


def free_port() -> int:
    """A TCP port free on the loopback interface now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


@dataclass
class WorkerNode:
    """A worker node of a :class:`LocalRayCluster`, known by its node-manager port."""

    port: int
    cpus: int
    alive: bool = True


@dataclass
class LocalRayCluster:
    """Head plus worker nodes, each a ``ray start`` of its own; a context manager.

    ``with LocalRayCluster() as cluster: cluster.add_node(); ...`` then run a
    campaign with ``address=cluster.address``; leaving the block stops every
    node (``ray stop``; this stops all Ray processes of this machine's user).
    """

    port: int = field(default_factory=free_port)
    """The head's GCS port."""
    nodes: list[WorkerNode] = field(default_factory=list)
    _started: bool = False

    @property
    def address(self) -> str:
        """What ``--address`` takes."""
        return f"127.0.0.1:{self.port}"

    def _run(self, *args: str) -> None:
        env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
        result = subprocess.run(
            [_ray_command(), *args],
            capture_output=True,
            text=True,
            timeout=_START_TIMEOUT_S,
            env=env,
            check=False,
        )
        if result.returncode != 0:
            tail = (result.stderr or result.stdout).strip().splitlines()[-5:]
            raise RuntimeError(f"ray {args[0]} failed: " + " | ".join(tail))

    def start(self) -> LocalRayCluster:
        """Start the head node (no CPUs of its own)."""
        self._run(
            "start",
            "--head",
            f"--port={self.port}",
            "--node-ip-address=127.0.0.1",
            "--num-cpus=0",
            "--include-dashboard=false",
            "--disable-usage-stats",
            f"--object-store-memory={_OBJECT_STORE_BYTES}",
            f"--system-config={_HEALTH_CHECK}",
        )
        self._started = True
        return self

    def add_node(self, cpus: int = 1) -> WorkerNode:
        """Start a worker node with ``cpus`` CPUs and join it to the head by address."""
        if not self._started:
            raise RuntimeError("start the head first")
        node = WorkerNode(free_port(), cpus)
        self._run(
            "start",
            f"--address={self.address}",
            f"--num-cpus={cpus}",
            f"--node-manager-port={node.port}",
            f"--object-store-memory={_OBJECT_STORE_BYTES}",
            "--disable-usage-stats",
        )
        self.nodes.append(node)
        self.wait_for_cpus(sum(n.cpus for n in self.nodes if n.alive))
        return node

    def wait_for_cpus(self, cpus: int, timeout_s: float = 60.0) -> None:
        """Block until the cluster reports ``cpus`` CPUs (nodes register asynchronously)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.cpus() == cpus:
                return
            time.sleep(0.5)
        raise RuntimeError(f"the cluster did not reach {cpus} CPUs in {timeout_s:.0f} s")

    def cpus(self) -> int:
        """CPUs of the live nodes, as the head sees them (``ray status``)."""
        env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
        result = subprocess.run(
            [_ray_command(), "status", f"--address={self.address}"],
            capture_output=True,
            text=True,
            timeout=60,
            env=env,
            check=False,
        )
        for line in result.stdout.splitlines():
            # e.g. " 0.0/2.0 CPU"
            parts = line.strip().split()
            if len(parts) == 2 and parts[1] == "CPU" and "/" in parts[0]:
                return round(float(parts[0].split("/")[1]))
        return 0

    def kill_node(self, node: WorkerNode) -> int:
        """Kill a worker node as a crash would (SIGKILL to its raylet and its workers).

        Returns the number of processes killed."""
        flag = f"--node_manager_port={node.port}"
        raylets = [pid for pid, line in _processes() if "raylet" in line and flag in line]
        children = [pid for pid, _ in _processes() if _parent(pid) in raylets]
        for pid in (*raylets, *children):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        node.alive = False
        return len(raylets) + len(children)

    def stop(self) -> None:
        """Stop every node (``ray stop --force``)."""
        if self._started:
            self._run("stop", "--force")
            self._started = False

    def __enter__(self) -> LocalRayCluster:
        return self.start()

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        self.stop()


def _processes() -> list[tuple[int, str]]:
    """(pid, command line) of this machine's processes (Linux /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                line = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                continue
            found.append((int(entry.name), line))
    return found


def _parent(pid: int) -> int:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return -1
    return int(stat.rsplit(")", 1)[1].split()[1])
