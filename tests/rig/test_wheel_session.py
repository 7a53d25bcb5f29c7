"""`hcsf session run CODE N --input wheel` end to end: a virtual SDL wheel drives the embedded rig."""

from __future__ import annotations

import sqlite3
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from hcsf.cli import main
from hcsf.rig.wheel import WheelInput
from hcsf.web.calibration import parse_calibration, save_calibration
from tests.rig.virtual_wheel import CALIBRATION, VirtualWheel

RELEASED, PRESSED = 32767, -32768
LEFT_LOCK, RIGHT_LOCK = -32768, 32767

Hcsf = Callable[..., tuple[int, str, str]]


@pytest.fixture
def hcsf(tmp_path: Path, monkeypatch, capsys) -> Hcsf:
    """`hcsf ARGS...` in-process on a fresh SQLite file and data folder: (code, stdout, stderr)."""
    monkeypatch.setenv("HCSF_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.setenv("HCSF_DATABASE_URL", f"sqlite:///{tmp_path / 'data' / 'study.sqlite'}")
    monkeypatch.setenv("HCSF_OPERATOR", "tester")

    def run(*args: str) -> tuple[int, str, str]:
        code = main(list(args))
        out, err = capsys.readouterr()
        return code, out, err

    assert run("db", "upgrade")[0] == 0
    assert run("participant", "add", "P001", "--skill", "3")[0] == 0
    assert run("assign", "P001", "--override", "hcsf", "--reason", "test")[0] == 0
    return run


@pytest.fixture
def wheel() -> Iterator[VirtualWheel]:
    w = VirtualWheel()
    w.set(LEFT_LOCK, PRESSED, RELEASED)  # the person holds full left lock and full throttle
    yield w
    w.close()


def _human_inputs(db: Path) -> list[tuple[float, float, float, float]]:
    with sqlite3.connect(db) as conn:
        return conn.execute(
            "SELECT t, human_steer, human_throttle, human_brake FROM step ORDER BY step"
        ).fetchall()


def _turn_after(monkeypatch, moves: dict[int, Callable[[], None]]) -> None:
    """Have the person make each move once the session has read the wheel that many times
    (the real read each time; the count only times the moves to the session, not the clock)."""
    real = WheelInput.read

    def read(self: WheelInput):
        if self.reads in moves:
            moves[self.reads]()
        return real(self)

    monkeypatch.setattr(WheelInput, "read", read)


@pytest.mark.slow
def test_a_person_at_the_wheel_drives_the_session(
    hcsf: Hcsf, tmp_path: Path, wheel, monkeypatch
) -> None:
    save_calibration(tmp_path / "data", parse_calibration(CALIBRATION), by="tester")
    _turn_after(monkeypatch, {25: lambda: wheel.set(RIGHT_LOCK, RELEASED, PRESSED),
                              40: wheel.unplug})  # fmt: skip
    code, out, err = hcsf("session", "run", "P001", "1", "--input", "wheel:Virtual Wheel",
                          "--minutes-scale", "0.005", "--countdown", "0")  # fmt: skip
    assert code == 0, err
    assert out.startswith("session 1 of P001 (unassisted) completed: 1.5 s, 45 steps")
    assert out.rstrip().endswith("; the wheel was unplugged for 5 ticks")  # reads 41-45
    assert err.startswith("reading the wheel 'Virtual Wheel' (wheel)\n")
    steps = _human_inputs(tmp_path / "data" / "study.sqlite")
    first, last = steps[:25], steps[25:]  # before and after the turn at the 25th read
    assert all(st >= 0 and th >= 0 and br == 0 for _, st, th, br in first), first
    assert any(st > 0 for _, st, _, _ in first) and any(th > 0 for _, _, th, _ in first)
    assert all(st <= 0 and th <= 0 and br >= 0 for _, st, th, br in last)  # right, brake
    assert any(st < 0 for _, st, _, _ in last) and any(br > 0 for _, _, _, br in last)


def test_wheel_refusals_are_one_line_and_store_nothing(hcsf: Hcsf, tmp_path: Path, wheel) -> None:
    run = ("session", "run", "P001", "1", "--countdown", "0")
    cases = [
        (("--input", "wheel"), "the wheel is not calibrated ("),
        (("--input", "joystick"), "--input must be wheel or wheel:NAME, got 'joystick'"),
        (("--input", "wheel", "--driver", "synthetic:2"), "--driver and --input are two"),
        (
            ("--input", "wheel:G29"),
            "no input device named 'G29' is connected (devices seen: 'Virtual Wheel' (wheel))",
        ),
    ]
    for i, (args, message) in enumerate(cases):
        if i == 1:
            save_calibration(tmp_path / "data", parse_calibration(CALIBRATION), by="tester")
        code, out, err = hcsf(*run, *args)
        assert code == 2 and out == "", args
        assert err.startswith("error: ") and message in err and err.count("\n") == 1, err
    with sqlite3.connect(tmp_path / "data" / "study.sqlite") as conn:
        assert conn.execute("SELECT count(*) FROM session_run").fetchone() == (0,)


@pytest.mark.slow
def test_the_wheel_drives_a_session_on_the_real_plugin(protocol_dir, tmp_path, make_plugin, wheel):
    """The wheel's inputs reach the runner on Assetto Corsa's plugin at its 25 Hz, as on the
    embedded rig (whether the game then takes the controls is the plugin's server-side mode)."""
    from hcsf.protocol import load_protocol
    from hcsf.rig import AssettoCorsaRig
    from hcsf.sim.track_io import default_circuit
    from hcsf.store import migrate
    from hcsf.store.db import make_engine, transaction
    from hcsf.store.participants import add_participant
    from hcsf.store.studies import ensure_study
    from hcsf.study.assignment import override
    from hcsf.study.clock import WallClock
    from hcsf.study.runner import run_session

    toml = protocol_dir / "protocol.toml"
    toml.write_text(toml.read_text().replace("control_rate_hz = 30", "control_rate_hz = 25"))
    protocol = load_protocol(protocol_dir)
    db = tmp_path / "ac.sqlite"
    engine = make_engine(f"sqlite:///{db}")
    migrate.upgrade(engine)
    with transaction(engine) as s:
        study = ensure_study(s, protocol, "t")
        add_participant(s, study.id, "P001", 3, "t")
        override(s, protocol, study, "P001", "hcsf", "test", "t")
    plugin = make_plugin()
    rig = AssettoCorsaRig(plugin.config(), track=default_circuit())
    source = WheelInput(parse_calibration(CALIBRATION))
    real_read = source.read

    def read():  # the person turns right and brakes at the 25th read
        if source.reads == 25:
            wheel.set(RIGHT_LOCK, RELEASED, PRESSED)
        return real_read()

    source.read = read  # type: ignore[method-assign]
    try:
        r = run_session(engine, protocol, "P001", 1, rig=rig, source=source, clock=WallClock(25),
                        monitor=None, actor="t", minutes_scale=0.005, countdown_s=0.0)  # fmt: skip
    finally:
        source.close()
        rig.close()
    assert r.status == "completed" and r.steps == 38, r
    steps = _human_inputs(db)
    first, last = steps[:25], steps[25:]
    assert any(st > 0 for _, st, _, _ in first) and any(th > 0 for _, _, th, _ in first)
    assert all(st <= 0 and th <= 0 and br >= 0 for _, st, th, br in last)
    assert any(st < 0 for _, st, _, _ in last) and any(br > 0 for _, _, _, br in last)
