"""Fixtures of the rig tests: the default circuit and the real plugin on loopback."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from hcsf.sim.track import Track
from hcsf.sim.track_io import default_circuit
from tests.rig.ac_plugin import PluginProcess


@pytest.fixture(scope="session")
def ring() -> Track:
    """The default circuit, loaded once."""
    return default_circuit()


def on_ring(ring: Track, i: int = 0, **car: object) -> dict[str, object]:
    """A stand-in car's spec at centre-line point ``i`` of the ring, heading along it."""
    return {"x": float(ring.x[i]), "y": float(ring.y[i]), "yaw": float(ring.heading[i]), **car}


@pytest.fixture
def make_plugin(tmp_path: Path, ring: Track) -> Iterator[Callable[..., PluginProcess]]:
    """Start the real plugin behind a stand-in game (``make_plugin(**spec)``); killed afterwards.

    By default the ego car drives the ring's centre line at 15 m/s, with no opponents.
    """
    plugins: list[PluginProcess] = []

    def make(start: bool = True, **spec: object) -> PluginProcess:
        spec.setdefault("ego", on_ring(ring, speed=15.0))
        spec.setdefault("track_length", float(ring.length))
        plugin = PluginProcess(tmp_path / f"plugin{len(plugins)}", **spec)
        plugins.append(plugin)
        if start:
            plugin.start()
        return plugin

    yield make
    for plugin in plugins:
        plugin.close()
