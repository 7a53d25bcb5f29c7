"""Fixtures of the rig tests: the default circuit and plugin stand-ins on loopback."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import replace

import pytest

from hcsf.rig.assetto import AcConfig, AssettoCorsaRig
from hcsf.sim.track import Track
from hcsf.sim.track_io import default_circuit
from tests.rig.ac_peer import AcPeer

#: Short waits: a loopback peer answers in well under a millisecond.
FAST = AcConfig(
    state_timeout=0.3,
    connect_timeout=2.0,
    connect_retry=0.05,
    reconnect_delay=0.02,
    management_timeout=2.0,
    opponent_timeout=0.5,
)


@pytest.fixture(scope="session")
def ring() -> Track:
    """The default circuit, loaded once."""
    return default_circuit()


@pytest.fixture
def make_peer(ring: Track) -> Iterator[Callable[..., AcPeer]]:
    """Start plugin stand-ins (``AcPeer(ring, **kwargs)``); all are closed afterwards."""
    peers: list[AcPeer] = []

    def make(**kwargs: object) -> AcPeer:
        peer = AcPeer(ring, **kwargs)  # type: ignore[arg-type]
        peers.append(peer)
        return peer

    yield make
    for peer in peers:
        peer.close()


@pytest.fixture
def connect(ring: Track) -> Iterator[Callable[..., AssettoCorsaRig]]:
    """Connect adapters to a peer (``connect(peer, track=..., **config)``); closed afterwards."""
    rigs: list[AssettoCorsaRig] = []

    def make(peer: AcPeer, track: Track | None = ring, **config: object) -> AssettoCorsaRig:
        rig = AssettoCorsaRig(replace(FAST, **{**peer.ports, **config}), track=track)  # type: ignore[arg-type]
        rigs.append(rig)
        return rig

    yield make
    for rig in rigs:
        rig.close()
