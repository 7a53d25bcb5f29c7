"""The upstream Assetto Corsa plugin, unmodified, in a process of its own on loopback.

``PluginProcess(spec)`` runs ``tests/rig/ac_game/game.py``: the stand-in game that loads
``plugin/sensors_par`` of assetto_corsa_gym from ../shared (the test skips, naming the path,
when it is absent) on free loopback ports. ``kill`` ends it as a crash would (SIGKILL),
``start`` starts it again on the same ports; ``log`` is what it printed (the plugin's own
log lines included); ``controls`` what its vJoy applied (the stand-in event device). ``stray`` sends a datagram the plugin cannot parse to its ego port.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path

from hcsf.rig.assetto import AcConfig
from tests.shared_files import shared_file

GAME = Path(__file__).resolve().parent / "ac_game" / "game.py"
PLUGIN = "peers/assetto_corsa_gym/plugin/sensors_par"
#: The config lines docs/rig.md has a lab change: vJoy run by the plugin, which then needs
#: the game at 100 frames per second. Every plugin of the tests runs them unless its spec's
#: ``config`` says otherwise (``STOCK``: the plugin's config.py as shipped).
SERVER_CONTROLS = {"vjoy_executed_by_server": True, "sampling_freq": 100}
STOCK = {"vjoy_executed_by_server": False, "sampling_freq": 50}


def free_ports() -> tuple[int, int, int]:
    """A free UDP port (ego) and two free TCP ports (opponents, management) on loopback."""
    socks = [socket.socket(socket.AF_INET, kind) for kind in (2, 1, 1)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return tuple(s.getsockname()[1] for s in socks)  # type: ignore[return-value]
    finally:
        for s in socks:
            s.close()


class PluginProcess:
    """The real plugin behind a stand-in game (see ``game.py`` for the spec's keys)."""

    def __init__(self, root: Path, **spec: object) -> None:
        self.plugin_dir = shared_file(PLUGIN)
        self.root = root
        root.mkdir(parents=True, exist_ok=True)
        self.ego_port, self.opponents_port, self.management_port = free_ports()
        self.spec = dict(spec)
        self.proc: subprocess.Popen[bytes] | None = None
        self.starts = 0
        self.log_path = root / "plugin.log"

    @property
    def ports(self) -> dict[str, int]:
        """The ports as ``AcConfig`` names them."""
        return {
            "ego_port": self.ego_port,
            "opponents_port": self.opponents_port,
            "management_port": self.management_port,
        }

    def config(self, **changes: object) -> AcConfig:
        """An adapter config for this plugin with short waits (loopback answers at once)."""
        base = dict(
            state_timeout=0.5, connect_timeout=4.0, management_timeout=3.0, opponent_timeout=1.0
        )
        return AcConfig(**{**base, **self.ports, **changes})  # type: ignore[arg-type]

    def start(self, timeout: float = 15.0, **changes: object) -> None:
        """Start the game and plugin (the spec updated by ``changes``); wait until it serves."""
        self.spec.update(changes)
        lines = {
            "ego_server_host_name": "127.0.0.1",
            "ego_server_port": self.ego_port,
            "opponents_server_host_name": "127.0.0.1",
            "opponents_server_port": self.opponents_port,
            "simulation_management_server_host_name": "127.0.0.1",
            "simulation_management_server_port": self.management_port,
        }
        spec = {
            **self.spec,
            "root": str(self.root),
            "plugin_dir": str(self.plugin_dir),
            "config": {**lines, **SERVER_CONTROLS, **dict(self.spec.get("config", {}))},  # type: ignore[arg-type]
        }
        path = self.root / f"spec-{self.starts}.json"
        path.write_text(json.dumps(spec))
        log = open(self.log_path, "ab")  # noqa: SIM115 (the child holds it)
        self.proc = subprocess.Popen(
            [sys.executable, "-u", str(GAME), str(path)], stdout=log, stderr=subprocess.STDOUT
        )
        log.close()
        self.starts += 1
        deadline = time.monotonic() + timeout
        while not self._serving():
            if self.proc.poll() is not None:
                raise RuntimeError(f"the plugin exited ({self.proc.returncode}):\n{self.log()}")
            if time.monotonic() > deadline:
                raise TimeoutError(f"the plugin did not start in {timeout} s:\n{self.log()}")
            time.sleep(0.05)

    def _serving(self) -> bool:
        """READY printed for this start and the management port accepting."""
        if self.log().count("READY") < self.starts:
            return False
        with socket.socket() as s:
            return s.connect_ex(("127.0.0.1", self.management_port)) == 0

    def kill(self) -> None:
        """End the plugin as a crash does (SIGKILL), and reap it."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def controls(self) -> list[dict[str, float]]:
        """Every control the plugin's vJoy applied so far (``frame``, ``steer``, ...), in order."""
        path = self.root / "controls.jsonl"
        if not path.exists():
            return []
        lines = path.read_text().splitlines()
        return [json.loads(line) for line in lines if line.endswith("}")]

    def stray(self, payload: bytes = b"hello from another tool") -> None:
        """One datagram the plugin's ego thread cannot parse, from another socket."""
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(payload, ("127.0.0.1", self.ego_port))

    def close(self) -> None:
        self.kill()
