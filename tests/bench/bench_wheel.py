"""Benchmark: a person's wheel to the applied control, through SDL's virtual wheel.

Run with `make bench BENCH=wheel` (about a minute). SDL's own virtual wheel
(``SDL_JoystickAttachVirtual``) stands for the participant's wheel; a "person" thread turns it
from lock to lock at random moments (every 0.2-0.6 s) while session 1 (unassisted) of the
packaged protocol runs on the embedded rig on the wall clock at the protocol's 30 Hz, read by
``hcsf.rig.wheel.WheelInput`` with the drive view's calibration, a fresh SQLite file.
``BENCH_WHEEL_SECONDS`` (60) sets the session's length.

Reports, from the same moves:

- **wheel to applied**: from the moment the wheel is turned (the virtual axis set) to the
  ``rig.apply`` whose steering increment first goes the new way, p50 / p99 / max. It holds the
  wait for the next tick (a fixed-rate loop samples the wheel once a tick: up to one period);
- **read to applied**: from the tick's wheel read that first saw the move to that apply (the
  wheel input's own part plus the tick's filter and bookkeeping), goal p99 <= 20 ms;
- **read**: the time of one ``WheelInput.read`` (SDL update and three calibrated axes);
- the loop's tick lateness (p50 / p99 / max, late ticks).

One clock (``time.perf_counter``), one process. Prints and writes out/bench/wheel.json.
"""

from __future__ import annotations

import json
import os
import platform
import random
import shutil
import sys
import tempfile
import threading
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO_ROOT))
SECONDS = float(os.environ.get("BENCH_WHEEL_SECONDS", "60"))
LOCKS = (-32768, 32767)  # raw left and right lock of the virtual wheel


def percentiles(values: list[float]) -> dict[str, float]:
    """p50, p99 and max in milliseconds."""
    ms = 1000.0 * np.asarray(values)
    return {"p50_ms": round(float(np.percentile(ms, 50)), 3),
            "p99_ms": round(float(np.percentile(ms, 99)), 3),
            "max_ms": round(float(ms.max()), 3), "n": int(ms.size)}  # fmt: skip


def main() -> None:
    from hcsf.protocol import load_protocol, packaged_protocol_dir
    from hcsf.rig import EmbeddedRig
    from hcsf.rig.wheel import WheelInput
    from hcsf.store import migrate
    from hcsf.store.db import make_engine, transaction
    from hcsf.store.participants import add_participant
    from hcsf.store.studies import ensure_study
    from hcsf.study.assignment import override
    from hcsf.study.clock import WallClock
    from hcsf.study.runner import run_session
    from hcsf.web.calibration import parse_calibration
    from tests.rig.virtual_wheel import CALIBRATION, VirtualWheel

    tmp = Path(tempfile.mkdtemp(prefix="bench-wheel-"))
    protocol = load_protocol(packaged_protocol_dir())
    engine = make_engine(f"sqlite:///{tmp / 'study.sqlite'}")
    migrate.upgrade(engine)
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "bench")
        add_participant(s, study.id, "P001", 3, "bench")
        override(s, protocol, study, "P001", "hcsf", "bench", "bench")
    wheel = VirtualWheel()
    wheel.set(0, 32767, 32767)  # centred, pedals released
    source = WheelInput(parse_calibration(CALIBRATION))
    rig = EmbeddedRig(seed=0)
    moves: list[tuple[float, float]] = []  # (perf_counter when turned, new steer sign)
    reads: list[tuple[float, float]] = []  # (perf_counter of the read, steer sign it saw)
    read_s: list[float] = []
    applies: list[tuple[float, float]] = []  # (perf_counter of apply, steer increment sign)
    read, apply = source.read, rig.apply

    def timed_read():  # bench-only instrumentation: when the wheel was read, what it saw
        t0 = time.perf_counter()
        u = read()
        t1 = time.perf_counter()
        read_s.append(t1 - t0)
        reads.append((t1, float(np.sign(u[0]))))
        return u

    def timed_apply(action):  # when the control was applied, which way it steered
        applies.append((time.perf_counter(), float(np.sign(np.asarray(action)[0]))))
        return apply(action)

    source.read = timed_read  # type: ignore[method-assign]
    rig.apply = timed_apply  # type: ignore[method-assign]
    done = threading.Event()

    def person() -> None:
        rnd, lock = random.Random(0), 0
        while not done.wait(rnd.uniform(0.2, 0.6)):
            lock = 1 - lock
            wheel.set(LOCKS[lock], 32767, 32767)
            moves.append((time.perf_counter(), 1.0 if lock == 0 else -1.0))  # left lock: +

    clock = WallClock(protocol.study.control_rate_hz)
    turner = threading.Thread(target=person, daemon=True)
    turner.start()
    try:
        result = run_session(engine, protocol, "P001", 1, rig=rig, source=source, clock=clock,
                             monitor=None, actor="bench", minutes_scale=SECONDS / 300.0,
                             countdown_s=0.0)  # fmt: skip
    finally:
        done.set()
        turner.join()
        source.close()
        wheel.close()
        rig.close()
    to_applied, read_to_applied = [], []
    for (t_move, way), nxt in zip(moves, [*moves[1:], (float("inf"), 0.0)], strict=True):
        seen = next((t for t, s in reads if t_move <= t < nxt[0] and s == way), None)
        done_at = next((t for t, s in applies if t_move <= t < nxt[0] and s == way), None)
        if seen is not None and done_at is not None:
            to_applied.append(done_at - t_move)
            read_to_applied.append(done_at - seen)
    lateness = np.array(clock.lateness)
    report = {
        "benchmark": "wheel",
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "load": [round(v, 2) for v in os.getloadavg()],
        "session": {"seconds": SECONDS, "status": result.status, "steps": result.steps,
                    "rate_hz": protocol.study.control_rate_hz, "moves": len(moves),
                    "moves_applied": len(to_applied)},
        "wheel_to_applied": percentiles(to_applied),
        "read_to_applied": percentiles(read_to_applied),
        "read": percentiles(read_s),
        "tick_lateness": {**percentiles(list(lateness)), "late_ticks": result.late_ticks},
    }  # fmt: skip
    out = REPO_ROOT / "out" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    (out / "wheel.json").write_text(json.dumps(report, indent=2))
    print(json.dumps(report, indent=2))
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
