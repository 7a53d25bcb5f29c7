"""Benchmark: a session on the real Assetto Corsa plugin on loopback, at the plugin's rate.

Run with `make bench BENCH=assetto`. The plugin is assetto_corsa_gym's ``sensors_par``, run
unmodified behind the stand-in game of tests/rig/ac_game/ (a process of its own, the car on
the default circuit's centre line at 15 m/s; ../shared must hold the plugin), at its default 25 Hz,
with the config lines docs/rig.md has a lab set for controls (``vjoy_executed_by_server = True``,
``sampling_freq = 100``: the game at 100 frames per second). This
process is the lab PC: the session runner on the wall clock with a protocol at 25 Hz
(``control_rate_hz = 25``; session 1 run under the HCSF filter with the shipped monitor), a
synthetic driver of skill 3, a fresh SQLite file. ``BENCH_ASSETTO_MINUTES`` (5) sets the
session's length.

Reports the loop's tick lateness (p50 / p99 / max, late ticks); the plugin's own jitter (its
states' ``timestamp_ac``, the plugin's ``perf_counter`` at sending, which is this machine's
CLOCK_MONOTONIC as ours is, against a fitted grid: the stand-in game's frame timing and the
plugin's own); how long ``observe`` waited for a fresh state and how old the state it
returned was; and the states the plugin sent (its ``steps``) against those the adapter
accepted, delivered, lost, dropped as late or duplicate, rejected; and the controls: replies
sent, those the plugin's vJoy applied (counted on the plugin's side, by the stand-in event
device its ``vjoy_linux`` writes to; less the release at close and one per reset, which the
plugin's own ``reset_car`` applies), per tick, and the plugin's ``total_errors_out_of_sync``.
Prints and writes out/bench/assetto.json.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO_ROOT))
MINUTES = float(os.environ.get("BENCH_ASSETTO_MINUTES", "5"))


def protocol_at(hz: int, folder: Path):
    """The packaged protocol at ``hz``, session 1 under the HCSF filter."""
    from hcsf.protocol import load_protocol, packaged_protocol_dir

    shutil.copytree(packaged_protocol_dir(), folder)
    path = folder / "protocol.toml"
    text = path.read_text().replace("control_rate_hz = 30", f"control_rate_hz = {hz}")
    text = text.replace('condition = "unassisted"', 'condition = "hcsf"', 1)
    path.write_text(text)
    return load_protocol(folder)


def percentiles(values: np.ndarray) -> dict[str, float]:
    """p50, p99 and max in milliseconds."""
    ms = 1000.0 * np.asarray(values)
    return {"p50_ms": round(float(np.percentile(ms, 50)), 2),
            "p99_ms": round(float(np.percentile(ms, 99)), 2),
            "max_ms": round(float(ms.max()), 2)}  # fmt: skip


def _is_release(control: dict[str, float]) -> bool:
    """The adapter's last control at close: wheel centred, throttle released, brake pressed."""
    return control["steer"] == 0 and control["throttle"] == -1 and control["brake"] > 0.99


def main() -> None:
    from hcsf.rig import AssettoCorsaRig, SyntheticInput
    from hcsf.safety.loading import load_monitor
    from hcsf.sim.track_io import default_circuit
    from hcsf.store import migrate
    from hcsf.store.db import make_engine, transaction
    from hcsf.store.participants import add_participant
    from hcsf.store.studies import ensure_study
    from hcsf.study.assignment import override
    from hcsf.study.clock import clock_for
    from hcsf.study.runner import run_session
    from tests.rig.ac_plugin import PluginProcess

    tmp = Path(tempfile.mkdtemp(prefix="bench-assetto-"))
    protocol = protocol_at(25, tmp / "study_protocol")
    engine = make_engine(f"sqlite:///{tmp / 'study.sqlite'}")
    migrate.upgrade(engine)
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "bench")
        add_participant(s, study.id, "P001", 3, "bench")
        override(s, protocol, study, "P001", "hcsf", "bench", "bench")
    ring = default_circuit()
    path = np.c_[ring.x, ring.y].tolist()  # the car drives the centre line: it stays on track
    plugin = PluginProcess(tmp / "plugin", ego={"path": path, "speed": 15.0},
                           track_length=float(ring.length))  # fmt: skip
    plugin.start()
    rig = AssettoCorsaRig(plugin.config(), track=ring)
    sent: dict[int, float] = {}  # steps -> the plugin's timestamp_ac (its perf_counter)
    waits: list[float] = []
    ages: list[float] = []
    handle, observe = rig._handle_datagram, rig.observe

    def timed_handle(data: bytes):  # bench-only instrumentation: when the plugin sent it
        state = handle(data)
        if state is not None:
            sent[state.steps] = json.loads(data)["timestamp_ac"]
        return state

    def timed_observe():  # how long observe waited, how old the state it returned was
        t0 = time.perf_counter()
        state = observe()
        now = time.perf_counter()
        waits.append(now - t0)
        ages.append(now - sent.get(rig.plugin_steps, now))
        return state

    rig._handle_datagram = timed_handle  # type: ignore[method-assign]
    rig.observe = timed_observe  # type: ignore[method-assign]
    clock = clock_for(rig, 25)  # PacedClock: the plugin's states pace the loop
    started = time.monotonic()
    try:
        source = SyntheticInput.of_skill(rig, 3, session=0, seed=0)
        result = run_session(engine, protocol, "P001", 1, rig=rig, source=source, clock=clock,
                             monitor=load_monitor(track=ring), actor="bench",
                             minutes_scale=MINUTES / 5.0, countdown_s=0.0)  # fmt: skip
    finally:
        wall = time.monotonic() - started
        rig.close()  # sends the release: let the plugin apply it before it is killed
        released = time.monotonic() + 2.0
        while plugin.controls()[-1:] != [] and not _is_release(plugin.controls()[-1]):
            if time.monotonic() > released:
                break
            time.sleep(0.05)
        plugin.kill()
    c = rig.counters
    log = plugin.controls()
    # less the release at close and the neutral control of each reset (the plugin's reset_car)
    applied = len(log) - (bool(log) and _is_release(log[-1])) - c.reconnects
    steps = np.array(sorted(sent))
    t = np.array([sent[k] for k in steps])  # perf_counter is CLOCK_MONOTONIC in both processes
    fit = np.polyfit(steps, t, 1)
    jitter = np.abs(t - np.polyval(fit, steps))
    lateness = np.array(clock.lateness)
    report = {
        "benchmark": "assetto",
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "load": [round(v, 2) for v in os.getloadavg()],
        "session": {"minutes": MINUTES, "status": result.status, "steps": result.steps,
                    "wall_s": round(wall, 1), "pauses": result.pauses,
                    "interventions": result.interventions},
        "tick_lateness": {**percentiles(lateness), "late_ticks": result.late_ticks},
        "plugin_send_jitter": {**percentiles(jitter), "period_ms": round(1000 * fit[0], 3)},
        "observe_wait": percentiles(np.array(waits)),
        "state_age_at_delivery": percentiles(np.array(ages)),
        "states": {"sent_by_plugin": c.sent_by_plugin, "accepted": c.accepted,
                   "delivered": c.delivered, "lost": c.lost, "late": c.late,
                   "duplicates": c.duplicates, "rejected": c.rejected, "timeouts": c.timeouts,
                   "links": c.links},
        "controls": {"ticks": result.steps, "sent": c.controls_sent,
                     "withheld": c.controls_withheld, "applied_by_plugin": applied,
                     "applied_per_tick": round(applied / max(result.steps, 1), 4),
                     "out_of_sync": c.out_of_sync, "resets": c.reconnects},
    }  # fmt: skip
    out = REPO_ROOT / "out" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    (out / "assetto.json").write_text(json.dumps(report, indent=2))
    print(json.dumps(report, indent=2))
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
