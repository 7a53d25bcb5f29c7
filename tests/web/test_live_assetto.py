"""`hcsf serve --rig assetto-corsa --input wheel`: dashboard-started sessions on Assetto Corsa.

A real uvicorn server on loopback over a real SQLite file serves the dashboard; its live host
drives the real plugin (assetto_corsa_gym's ``plugin/sensors_par``, unmodified, behind the
stand-in game of tests/rig/ac_game/; skipped, naming the path, without ../shared) and reads
SDL's virtual wheel, calibrated as the drive view calibrates. A session started over HTTP is
driven by the wheel, each tick's control applied by the plugin's vJoy, and stored; the starts
the rig, the monitor or the rates refuse fail before the countdown with the CLI's lines.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import httpx
import numpy as np
import pytest

from hcsf.protocol import packaged_protocol_dir
from hcsf.sim.track_io import default_circuit
from hcsf.web.calibration import parse_calibration, save_calibration
from hcsf.web.live import LiveOptions
from tests.rig.ac_plugin import STOCK, PluginProcess
from tests.rig.virtual_wheel import CALIBRATION, VirtualWheel
from tests.web.conftest import TIMEOUT_S, csrf_of, log_in
from tests.web.live_rig import recorded_steps, run_of, serve_rig, until

RELEASED, PRESSED = 32767, -32768  # the virtual pedals read +1 at rest
LEFT_LOCK, RIGHT_LOCK = -32768, 32767
PARTICIPANTS = {"P001": "unassisted", "P002": "hcsf", "P003": "unassisted", "P004": "unassisted"}


def protocol_at_25_hz(folder: Path) -> Path:
    """The packaged protocol at the plugin's 25 Hz, with the assigned condition in session 1."""
    shutil.copytree(packaged_protocol_dir(), folder)
    toml = folder / "protocol.toml"
    text = toml.read_text(encoding="utf-8").replace("control_rate_hz = 30", "control_rate_hz = 25")
    first = 'number = 1\nduration_min = 5\ncondition = "unassisted"'
    assert first in text
    toml.write_text(text.replace(first, first.replace("unassisted", "assigned")), "utf-8")
    return folder


def start(client: httpx.Client, code: str) -> None:
    started = client.post(f"/participants/{code}/sessions/1/start",
                          data={"csrf": csrf_of(client), "driver": "person"})  # fmt: skip
    assert started.status_code == 303, started.text


@pytest.mark.slow
def test_a_dashboard_session_drives_assetto_corsa_with_the_wheel(tmp_path, monkeypatch) -> None:
    ring = default_circuit()
    plugin = PluginProcess(
        tmp_path / "plugin", ego={"path": np.c_[ring.x, ring.y].tolist(), "speed": 15.0},
        track_length=float(ring.length),  # the car drives the centre line: never off track
        fast_lane=[[float(x), float(y)] for x, y in zip(ring.x[::4], ring.y[::4], strict=True)],
        half_width=6.0,
    )  # fmt: skip
    plugin.start()
    wheel = VirtualWheel()
    wheel.set(LEFT_LOCK, PRESSED, RELEASED)  # full left lock, full throttle
    options = LiveOptions(minutes_scale=0.01, countdown_s=0.0, rig="assetto-corsa",
                          ac=plugin.config(), wheel="wheel:Virtual Wheel")  # fmt: skip
    served = serve_rig(tmp_path / "study", PARTICIPANTS, env=monkeypatch.setenv,
                       protocol_dir=protocol_at_25_hz(tmp_path / "protocol"), options=options)  # fmt: skip
    try:
        rig = next(served)
        save_calibration(rig.data_dir, parse_calibration(CALIBRATION), by="tester")
        with httpx.Client(base_url=rig.url, timeout=TIMEOUT_S) as client:
            log_in(client)
            start(client, "P001")  # unassisted: no monitor of the plugin's track is needed
            live = rig.host.current()
            assert live.input is None  # the wheel, not the drive view
            until(lambda: not live.active or (live.progress and live.progress.t > 1.0),
                  what=lambda: live.message)  # fmt: skip
            assert live.active, live.message
            wheel.set(RIGHT_LOCK, RELEASED, PRESSED)  # the person turns right and brakes
            assert live.wait(60), live.state()
            assert live.status == "finished", live.message
            run = run_of(rig.engine, live.run_id)
            assert (run.status, run.rig) == ("completed", "assetto-corsa")
            steps = recorded_steps(rig.engine, live.run_id)
            assert len(steps) == round(5 * 60 * 0.01 * 25)  # 75 ticks at the plugin's rate
            turn = next(i for i, s in enumerate(steps) if s.human_steer < 0)  # the turn at ~1 s
            first, last = steps[:turn], steps[turn:]  # the recorded increments follow the wheel
            assert 15 <= turn < 60 and any(s.human_steer > 0 for s in first)
            assert all(s.human_steer >= 0 and s.human_brake == 0 for s in first)
            assert all(s.human_steer <= 0 and s.human_throttle <= 0 for s in last)
            assert any(s.human_brake > 0 for s in last)
            applied = until(lambda: len(got := plugin.controls()) == len(steps) + 1 and got,
                            timeout=10, what=lambda: f"{len(plugin.controls())} controls")  # fmt: skip
            assert applied[0]["steer"] < 0 < applied[-2]["steer"]  # the client's left, right
            assert applied[-2]["brake"] > 0 and applied[-1]["throttle"] == pytest.approx(-1)

            refusals = {
                "P002": "no monitor for track 'hcsf_ring' (",  # assisted, on the plugin's track
                "P003": "Assetto Corsa rig: the plugin ignores controls (vjoy_executed_by_",
                "P004": "the rig runs at 10 Hz (the plugin's ego_sampling_freq, plugin/sensors",
            }
            for code, line in refusals.items():
                if code == "P003":
                    plugin.kill()
                    plugin.start(config=STOCK)
                if code == "P004":
                    plugin.kill()
                    plugin.start(config={"ego_sampling_freq": 10})
                start(client, code)
                live = rig.host.current()
                assert live.wait(60) and live.status == "failed", live.state()
                assert live.message.startswith(line) and "\n" not in live.message, live.message
                assert live.progress is None or live.progress.status != "running"
                assert "hcsf train --track FILE" in live.message if code == "P002" else True
    finally:
        served.close()
        wheel.close()
        plugin.close()
