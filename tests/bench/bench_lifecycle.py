"""Benchmark: every way a session run can end closes it (issue 26).

Run with `make bench BENCH=lifecycle`. Real `hcsf` processes over a fresh SQLite file, real
signals, a real small filesystem:

1. **kill -9 of `hcsf serve` mid-session, then a restart**: seconds from the restart until the
   run reads `interrupted` in the database (no request made; goal ≤ 10 s), and until the
   server answers its first request, for comparison. ``BENCH_LIFECYCLE_REPEATS`` (3) times.
   And a `hcsf session run` killed beside a running server: seconds until its watch marks it.
2. **SIGTERM to `hcsf serve` mid-session**: the run's status when the process has exited
   (goal: `aborted`), seconds from the signal to the exit, steps kept and contiguous, the exit
   code. As often.
3. **the database on a full disk mid-session**: a tmpfs of 32 MiB (mounted as root, or in a
   user namespace with `unshare -rm`; skipped where neither works) filled to leave the run's
   closing reserve (8 MiB) and a few hundred kB for steps; `hcsf session run` drives until
   the disk is full. The run's status when the process has exited (goal: `aborted`), the
   command's line, the steps kept against those in the database and contiguous, SQLite's
   integrity check; then `hcsf session list` on the disk filled to its last byte (goal: exit
   0, or one line naming the file). The same with SQLite's own page limit
   (`PRAGMA max_page_count`) in this process, which needs no root.

Prints and writes out/bench/lifecycle.json.
"""

from __future__ import annotations

import json
import os
import platform
import re
import shutil
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path

import httpx

REPO_ROOT = Path(__file__).resolve().parents[2]
REPEATS = int(os.environ.get("BENCH_LIFECYCLE_REPEATS", "3"))
PASSWORD = "bench password 1"
STEPS_BEFORE = 90
"""Steps recorded (3 s driven) before the kill or the signal."""
TMPFS_MIB = 32
LEFT_FOR_STEPS_KIB = 300


def _env(db: Path) -> dict[str, str]:
    paths = [str(REPO_ROOT / "platform"), str(REPO_ROOT / "analysis")]
    return {**os.environ, "HCSF_DATABASE_URL": f"sqlite:///{db}", "HCSF_OPERATOR": "bench",
            "PYTHONPATH": os.pathsep.join(paths), "PYTHONUNBUFFERED": "1"}  # fmt: skip


def hcsf(db: Path, *args: str, stdin: str = "") -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hcsf.cli", *args], env=_env(db), input=stdin,
                          capture_output=True, text=True, timeout=600)  # fmt: skip


def query(db: Path, sql: str) -> list[tuple]:
    conn = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        return conn.execute(sql).fetchall()
    finally:
        conn.close()


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def prepare(db: Path, codes: list[str]) -> None:
    """A migrated study with the bench's login and `codes` registered and assigned."""
    steps = [("db", "upgrade"), ("user", "add", "bench", "--password-stdin")]
    steps += [s for c in codes for s in (("participant", "add", c, "--skill", "3"), ("assign", c))]
    for args in steps:
        done = hcsf(db, *args, stdin=PASSWORD + "\n")
        assert done.returncode == 0, done.stderr


def serve(db: Path, port: int) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hcsf.cli", "serve", "--port", str(port)],
                            env=_env(db), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)  # fmt: skip


def answering(port: int, process: subprocess.Popen, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert process.poll() is None, process.stdout.read()
        try:
            httpx.get(f"http://127.0.0.1:{port}/login", timeout=1)
            return
        except httpx.TransportError:
            time.sleep(0.05)
    raise RuntimeError("the server did not answer")


def start_session(port: int, code: str) -> None:
    """Log in and start `code`'s session 1 with a synthetic driver (the dashboard's form)."""
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=120) as client:
        page = client.get("/login").text
        token = re.search(r'name="form_token" value="([^"]*)"', page).group(1)
        client.post("/login", data={"username": "bench", "password": PASSWORD,
                                    "form_token": token})  # fmt: skip
        csrf = re.search(r'name="csrf" value="([^"]*)"', client.get("/").text).group(1)
        r = client.post(f"/participants/{code}/sessions/1/start",
                        data={"csrf": csrf, "driver": "synthetic", "skill": "3"})  # fmt: skip
        assert r.status_code == 303, r.text


def until_steps(db: Path, run: int, process: subprocess.Popen, steps: int) -> None:
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        assert process.poll() is None, process.stdout.read()
        rows = query(db, f"SELECT count(*) FROM step WHERE session_run_id = {run}")
        if rows[0][0] >= steps:
            return
        time.sleep(0.1)
    raise RuntimeError(f"run {run} did not record {steps} steps")


def run_state(db: Path, run: int) -> tuple[str, float | None, int, bool]:
    """(status, driven s, steps stored, steps contiguous from 0)."""
    [(status, driven)] = query(db, f"SELECT status, duration_s FROM session_run WHERE id = {run}")
    [(n, top)] = query(db, f"SELECT count(*), max(step) FROM step WHERE session_run_id = {run}")
    return status, driven, n, top is None or top + 1 == n


# --- 1. kill -9 and a restart ----------------------------------------------------------------


def killed_server(work: Path) -> list[dict]:
    db = work / "kill.sqlite"
    codes = [f"K{k:03d}" for k in range(REPEATS)]
    prepare(db, codes)
    out = []
    for k, code in enumerate(codes, start=1):
        port = free_port()
        server = serve(db, port)
        answering(port, server)
        start_session(port, code)
        until_steps(db, k, server, STEPS_BEFORE)
        server.kill()  # SIGKILL: nothing can close the run
        server.communicate(timeout=30)
        left = run_state(db, k)
        restarted = time.monotonic()
        again = serve(db, port)
        found_s = answered_s = None
        while found_s is None or answered_s is None:
            now = time.monotonic() - restarted
            if now > 60:
                break
            if found_s is None and run_state(db, k)[0] == "interrupted":
                found_s = now
            if answered_s is None:
                try:
                    httpx.get(f"http://127.0.0.1:{port}/login", timeout=0.5)
                    answered_s = time.monotonic() - restarted
                except httpx.TransportError:
                    pass
            time.sleep(0.05)
        again.send_signal(signal.SIGTERM)
        again.communicate(timeout=60)
        status, driven, steps, contiguous = run_state(db, k)
        out.append({"left": left[0], "interrupted_after_s": found_s,
                    "first_answer_after_s": answered_s, "status": status, "steps": steps,
                    "driven_s": driven, "contiguous": contiguous})  # fmt: skip
        print(f"kill -9: {out[-1]}", flush=True)
    return out


def killed_runner_while_serving(work: Path) -> list[dict]:
    """`hcsf session run` killed with SIGKILL while `hcsf serve` runs beside it: seconds until
    the server's watch (every 2 s) marks the run interrupted."""
    db = work / "watch.sqlite"
    codes = [f"W{k:03d}" for k in range(REPEATS)]
    prepare(db, codes)
    port = free_port()
    server = serve(db, port)
    answering(port, server)
    out = []
    try:
        for k, code in enumerate(codes, start=1):
            runner = subprocess.Popen([sys.executable, "-m", "hcsf.cli", "session", "run", code,
                                       "1", "--driver", "synthetic:3", "--countdown", "0"],
                                      env=_env(db), stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL)  # fmt: skip
            until_steps(db, k, runner, STEPS_BEFORE)
            runner.kill()
            runner.wait()
            killed = time.monotonic()
            while run_state(db, k)[0] == "running" and time.monotonic() - killed < 60:
                time.sleep(0.05)
            status, _, steps, contiguous = run_state(db, k)
            out.append({"interrupted_after_s": round(time.monotonic() - killed, 3),
                        "status": status, "steps": steps, "contiguous": contiguous})  # fmt: skip
            print(f"kill -9 of a runner beside the server: {out[-1]}", flush=True)
    finally:
        server.send_signal(signal.SIGTERM)
        server.communicate(timeout=60)
    return out


# --- 2. SIGTERM --------------------------------------------------------------------------------


def stopped_server(work: Path) -> list[dict]:
    db = work / "term.sqlite"
    codes = [f"T{k:03d}" for k in range(REPEATS)]
    prepare(db, codes)
    out = []
    for k, code in enumerate(codes, start=1):
        port = free_port()
        server = serve(db, port)
        answering(port, server)
        start_session(port, code)
        until_steps(db, k, server, STEPS_BEFORE)
        sent = time.monotonic()
        server.send_signal(signal.SIGTERM)
        text, _ = server.communicate(timeout=60)
        exit_s = time.monotonic() - sent
        status, driven, steps, contiguous = run_state(db, k)
        out.append({"status_at_exit": status, "exit_after_s": round(exit_s, 3),
                    "returncode": server.returncode, "steps": steps, "driven_s": driven,
                    "contiguous": contiguous,
                    "said": [line for line in text.splitlines() if "steps kept" in line]})  # fmt: skip
        print(f"SIGTERM: {out[-1]}", flush=True)
    return out


# --- 3. a full disk -----------------------------------------------------------------------------


def full_disk() -> dict:
    """On a tmpfs of our own (we are root here, maybe in a user namespace)."""
    mount = Path(tempfile.mkdtemp(prefix="hcsf-bench-full-"))
    subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={TMPFS_MIB}m", "tmpfs", str(mount)],
                   check=True)  # fmt: skip
    try:
        db = mount / "study.sqlite"
        prepare(db, ["F001", "F002"])
        free = shutil.disk_usage(mount).free
        filler = mount / "filler"
        leave = 8 * 1024 * 1024 + LEFT_FOR_STEPS_KIB * 1024 + 64 * 1024  # reserve, steps, lock
        with open(filler, "wb") as f:
            f.truncate(0)
            os.posix_fallocate(f.fileno(), 0, free - leave)
        began = time.monotonic()
        done = hcsf(db, "session", "run", "F001", "1", "--driver", "synthetic:3", "--countdown",
                    "0")  # fmt: skip
        ran_s = time.monotonic() - began
        status, driven, steps, contiguous = run_state(db, 1)
        integrity = query(db, "PRAGMA integrity_check")[0][0]
        said = done.stdout.strip().splitlines()[-1] if done.stdout.strip() else done.stderr
        kept = re.search(r"; (\d+) steps kept", said)
        # a second runner killed mid-session leaves its run running (and its reserve) ...
        orphan = subprocess.Popen([sys.executable, "-m", "hcsf.cli", "session", "run", "F002",
                                   "1", "--driver", "synthetic:3", "--countdown", "0"],
                                  env=_env(db), stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)  # fmt: skip
        until_steps(db, 2, orphan, 30)
        orphan.kill()
        orphan.wait()
        fill_up(filler)  # ... then the disk filled to its last byte, and a listing
        listed = hcsf(db, "session", "list")
        free_for_list = shutil.disk_usage(mount).free
        # the next start on the full disk: the dead run is found, its reserve freed for that
        nxt = hcsf(db, "session", "run", "F002", "2", "--driver", "synthetic:3", "--countdown",
                   "0", "--minutes-scale", "0.01")  # fmt: skip
        return {
            "filesystem": f"tmpfs {TMPFS_MIB} MiB",
            "session_run_returncode": done.returncode,
            "session_run_said": said,
            "seconds_driven_before_full": round(ran_s, 1),
            "status_at_exit": status,
            "steps_in_database": steps,
            "steps_said_kept": int(kept.group(1)) if kept else None,
            "contiguous": contiguous,
            "driven_s": driven,
            "integrity_check": integrity,
            "free_bytes_for_list": free_for_list,
            "session_list_returncode": listed.returncode,
            "session_list_said": listed.stdout.strip().splitlines()[-3:]
            if listed.returncode == 0
            else listed.stderr.strip(),
            "killed_run_after_next_start": run_state(db, 2)[0],
            "next_start_said": (nxt.stderr + nxt.stdout).strip().splitlines(),
            "integrity_check_at_end": query(db, "PRAGMA integrity_check")[0][0],
        }
    finally:
        subprocess.run(["umount", "--lazy", str(mount)], check=False)
        mount.rmdir()


def fill_up(filler: Path) -> None:
    """Grow ``filler`` until its filesystem has not one byte left."""
    with open(filler, "ab", buffering=0) as f:
        for chunk in (1 << 20, 1 << 16, 1 << 12, 1 << 9, 1):
            try:
                while True:
                    f.write(b"\0" * chunk)
            except OSError:
                pass


def full_disk_anywhere() -> dict:
    """`full_disk` as root, else in a user namespace, else skipped (said so)."""
    if os.geteuid() == 0:
        return full_disk()
    unshare = shutil.which("unshare")
    if unshare is None:
        return {"skipped": "not root and no unshare"}
    done = subprocess.run([unshare, "-rm", sys.executable, __file__, "full-disk"],
                          capture_output=True, text=True, timeout=900)  # fmt: skip
    if done.returncode != 0:
        return {"skipped": f"no tmpfs in a user namespace: {done.stderr.strip()[-300:]}"}
    return json.loads(done.stdout.strip().splitlines()[-1])


def page_limit(work: Path) -> dict:
    """SQLite's own limit (`PRAGMA max_page_count`) reached mid-session, in this process."""
    sys.path[:0] = [str(REPO_ROOT / "platform")]
    from sqlalchemy import event

    from hcsf.protocol import load_protocol, packaged_protocol_dir
    from hcsf.rig import EmbeddedRig, SyntheticInput
    from hcsf.store.db import make_engine
    from hcsf.study.clock import VirtualClock
    from hcsf.study.runner import run_session

    db = work / "limit.sqlite"
    prepare(db, ["L001"])
    [(pages,)] = query(db, "PRAGMA page_count")
    engine = make_engine(f"sqlite:///{db}")
    event.listen(engine, "connect",
                 lambda dbapi, _: dbapi.execute(f"PRAGMA max_page_count={pages + 60}"))  # fmt: skip
    rig = EmbeddedRig(seed=1)
    try:
        r = run_session(engine, load_protocol(packaged_protocol_dir()), "L001", 1, rig=rig,
                        source=SyntheticInput.of_skill(rig, 3, seed=1), clock=VirtualClock(),
                        monitor=None, actor="bench")  # fmt: skip
    finally:
        rig.close()
        engine.dispose()
    status, _, steps, contiguous = run_state(db, r.run_id)
    return {"status_at_return": status, "result_status": r.status, "message": r.message,
            "steps_in_database": steps, "steps_result": r.steps, "contiguous": contiguous,
            "integrity_check": query(db, "PRAGMA integrity_check")[0][0]}  # fmt: skip


def main() -> None:
    if sys.argv[1:] == ["full-disk"]:  # the child in a user namespace
        print(json.dumps(full_disk()))
        return
    with tempfile.TemporaryDirectory(prefix="hcsf-bench-lifecycle-") as tmp:
        work = Path(tmp)
        result = {
            "date": datetime.now(UTC).isoformat(timespec="seconds"),
            "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
            "kill_9_then_restart": killed_server(work),
            "kill_9_of_a_runner_while_serving": killed_runner_while_serving(work),
            "sigterm_mid_session": stopped_server(work),
            "full_disk": full_disk_anywhere(),
            "page_limit": page_limit(work),
        }
    print(json.dumps(result, indent=2))
    out = REPO_ROOT / "out" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    (out / "lifecycle.json").write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
