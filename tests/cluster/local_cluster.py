"""A real local Ray cluster for the tests and tests/bench/bench_ray.py: `ray start --head` with
N CPUs and a temporary dir, inside a network namespace of its own that has only loopback (Ray
binds the machine's primary address otherwise: docs/cluster.md). Drivers run in the same
namespace (`RayCluster.run`); the cluster is stopped by killing exactly the processes in that
namespace, never with `ray stop` (which ends every Ray process of the user on the machine)."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
PORT = 6379  # the namespace is the cluster's own: no other process can hold its ports
ADDRESS = f"127.0.0.1:{PORT}"


@dataclass
class RayCluster:
    """A running test cluster: its namespace holder's PID, address and temporary dir."""

    holder: subprocess.Popen
    address: str
    temp_dir: Path

    @property
    def netns(self) -> str:
        """The namespace's identity, as /proc/PID/ns/net names it (net:[inode])."""
        return os.readlink(f"/proc/{self.holder.pid}/ns/net")

    def command(self, *args: str | Path) -> list[str]:
        """``args`` run inside the cluster's network namespace."""
        return ["nsenter", f"--net=/proc/{self.holder.pid}/ns/net", *map(str, args)]

    def run(self, *args: str | Path, timeout: float = 240, **kw) -> subprocess.CompletedProcess:
        """Run ``args`` in the namespace (a driver), with the test environment; output captured."""
        return subprocess.run(self.command(*args), capture_output=True, text=True,
                              timeout=timeout, env=env(), **kw)  # fmt: skip

    def pids(self) -> list[int]:
        """Every process in the cluster's namespace, the holder included."""
        found = []
        for entry in Path("/proc").iterdir():
            if entry.name.isdigit():
                try:
                    if os.readlink(entry / "ns" / "net") == self.netns:
                        found.append(int(entry.name))
                except OSError:  # gone, or not ours to read
                    continue
        return found

    def worker_pids(self) -> list[int]:
        """The cluster's Python worker processes (Ray names them ray::…)."""
        workers = []
        for pid in self.pids():
            try:
                cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
            except OSError:
                continue
            if cmdline.startswith(b"ray::"):
                workers.append(pid)
        return workers


def env() -> dict[str, str]:
    """The tests' environment, with the repository root importable (the tests' task functions)
    and no RAY_ADDRESS of the machine's."""
    e = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    e["PYTHONPATH"] = os.pathsep.join([str(ROOT), e.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    e["PATH"] = f"{BIN}{os.pathsep}{e.get('PATH', '')}"
    e["RAY_USAGE_STATS_ENABLED"] = "0"
    return e


def stop(cluster: RayCluster) -> None:
    """Kill exactly the processes in the cluster's namespace (the holder last), then its dir."""
    for _ in range(3):
        pids = [p for p in cluster.pids() if p != cluster.holder.pid]
        if not pids:
            break
        for pid in pids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        time.sleep(0.5)
    cluster.holder.kill()
    cluster.holder.wait(10)
    shutil.rmtree(cluster.temp_dir, ignore_errors=True)


def start(cpus: int) -> RayCluster:
    """A Ray head with ``cpus`` CPUs in a new loopback-only network namespace."""
    holder = subprocess.Popen(["unshare", "-n", "sleep", "infinity"])
    # a short path: Ray's socket paths under it must stay under the 107-byte limit
    temp_dir = Path(tempfile.mkdtemp(prefix="hcsfray", dir="/tmp"))
    cluster = RayCluster(holder, ADDRESS, temp_dir)
    try:
        for _ in range(50):  # unshare has made the namespace once its child is sleep
            if os.readlink(f"/proc/{holder.pid}/ns/net") != os.readlink("/proc/self/ns/net"):
                break
            time.sleep(0.1)
        subprocess.run(cluster.command("ip", "link", "set", "lo", "up"), check=True)
        started = cluster.run(BIN / "ray", "start", "--head", "--port", str(PORT), "--num-cpus",
                              str(cpus), "--temp-dir", temp_dir, "--include-dashboard", "false",
                              "--disable-usage-stats", timeout=180)  # fmt: skip
        if started.returncode != 0:
            raise RuntimeError(f"ray start failed: {started.stdout}{started.stderr}")
    except BaseException:
        stop(cluster)
        raise
    return cluster
