"""`--ray` and its neighbours on `simulate-study` and `evaluate-filters`: bad input is one line,
exit 2, before any work starts (no folder made, nothing simulated)."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest


def closed_address() -> str:
    """A loopback host:port nothing listens on (bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"127.0.0.1:{port}"


def test_replications_to_an_unreachable_cluster_stop_before_any_work(run_cli, tmp_path: Path):
    address = closed_address()
    out = tmp_path / "reps"
    code, _, err = run_cli("simulate-study", "--participants", "2", "--replications", "2",
                           "--out", out, "--ray", address)  # fmt: skip
    assert code == 2
    assert err.strip().count("\n") == 0 and f"--ray {address}: no Ray cluster answers" in err
    assert not out.exists()


def test_ray_address_comes_from_the_environment(run_cli, tmp_path: Path, monkeypatch):
    address = closed_address()
    monkeypatch.setenv("RAY_ADDRESS", address)
    code, _, err = run_cli("simulate-study", "--participants", "2", "--replications", "1",
                           "--out", tmp_path / "reps")  # fmt: skip
    assert code == 2 and address in err


def test_filter_seeds_on_an_unreachable_cluster_stop_before_any_work(run_cli, tmp_path: Path):
    address = closed_address()
    code, out, err = run_cli("evaluate-filters", "--seeds", "0-3", "--ray", address,
                             "--out", tmp_path / "f")  # fmt: skip
    assert code == 2 and f"--ray {address}: no Ray cluster answers" in err
    assert out == "" and not (tmp_path / "f").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--replications", "2"), "name it with --out DIR"),
        (("--replications", "0", "--out", "x"), "--replications must be at least 1"),
        (("--out", "x"), "--out and --ray apply only with --replications"),
        (("--replications", "2", "--out", "x", "--ray", "nohost"), "not a cluster address"),
        (("--replications", "2", "--out", "x", "--minutes-scale", "0"), "--minutes-scale must be"),
    ],
)
def test_replication_options_are_checked(run_cli, tmp_path: Path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("HCSF_DATABASE_URL", f"sqlite:///{tmp_path / 's.db'}")
    code, _, err = run_cli("simulate-study", "--participants", "2", *args)
    assert code == 2 and message in err
    assert not (tmp_path / "x").exists() and not (tmp_path / "s.db").exists()


def test_replications_refuse_a_database_on_the_command_line(run_cli, tmp_path: Path):
    code, _, err = run_cli("--db", f"sqlite:///{tmp_path / 's.db'}", "simulate-study",
                           "--participants", "2", "--replications", "2",
                           "--out", tmp_path / "reps")  # fmt: skip
    assert code == 2 and "--db does not apply with --replications" in err
    assert not (tmp_path / "reps").exists() and not (tmp_path / "s.db").exists()


def test_replications_refuse_a_folder_in_use(run_cli, tmp_path: Path):
    (tmp_path / "old.txt").write_text("kept")
    code, _, err = run_cli("simulate-study", "--participants", "2", "--replications", "2",
                           "--out", tmp_path)  # fmt: skip
    assert code == 2 and "already exists and is not an empty folder" in err
    assert [p.name for p in tmp_path.iterdir()] == ["old.txt"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--seeds", "5-2"), "--seeds must be A-B with 0 ≤ A ≤ B"),
        (("--seeds", "a-b"), "--seeds must be A-B with whole numbers"),
        (("--ray", "127.0.0.1:1"), "--ray applies only with --seeds A-B"),
    ],
)
def test_filter_seed_options_are_checked(run_cli, args, message):
    code, out, err = run_cli("evaluate-filters", "--minutes", "0.01", *args)
    assert code == 2 and message in err and out == ""
