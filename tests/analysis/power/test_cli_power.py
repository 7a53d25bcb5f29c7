"""`hcsf power --from PILOT --out DIR` through the real entry point: its files, the same
results with any worker count, and bad input refused in one line before any work."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from hcsf.cli import main
from hcsf_analysis.hypotheses import VERDICTS
from tests.analysis.power.conftest import small_pilot

pytestmark = pytest.mark.filterwarnings("ignore")


def _power(capsys, pilot: Path, out: Path, *extra: str) -> tuple[int, str, str]:
    code = main(["power", "--from", str(pilot), "--out", str(out), "--no-static", *extra])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.mark.slow  # 2 × 8 studies, one run on two spawned processes
def test_same_seed_same_files_with_one_or_two_workers(pilot_export: Path, tmp_path: Path, capsys):
    args = ("--participants", "9,12", "--studies", "4", "--seed", "5",
            "--effect", "failures_per_min=-0.4")  # fmt: skip
    one, two = tmp_path / "one", tmp_path / "two"
    code, out, err = _power(capsys, pilot_export, one, *args, "--workers", "1")
    assert code == 0, err
    assert "80%" in out
    code, _, err = _power(capsys, pilot_export, two, *args, "--workers", "2")
    assert code == 0, err
    for name in ("power.csv", "power.json", "preregistration.md"):
        assert (one / name).read_bytes() == (two / name).read_bytes(), name
    table = pd.read_csv(one / "power.csv")
    assert list(table.columns) == ["claim", "participants", "verdict", "probability",
                                   "ci_low", "ci_high"]  # fmt: skip
    assert set(table["verdict"]) == set(VERDICTS) and table["claim"].nunique() == 8
    sums = table.groupby(["claim", "participants"])["probability"].sum()
    assert sums.round(12).eq(1.0).all()
    record = json.loads((one / "power.json").read_text())
    assert record["inputs"]["effects"] == {"failures_per_min": -0.4}
    assert record["inputs"]["group_sizes"]["12"] == {"hcsf": 4, "lrsf": 4, "unassisted": 4}
    assert set(record["fits"]["agency"]["variance"]) == {"participant", "session", "residual"}
    assert "statsmodels" in record["versions"] and "hcsf" in record["versions"]
    assert (one / "power.html").stat().st_size > 0
    assert "Sample size was chosen by simulation" in (one / "preregistration.md").read_text()


def _refused(capsys, pilot: Path, out: Path, *extra: str) -> str:
    code, _, err = _power(capsys, pilot, out, "--studies", "2", *extra)
    assert code == 2
    assert len(err.strip().splitlines()) == 1, err
    assert not out.exists()  # refused before any work
    return err


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        (("--effect", "failures_per_min"), "--effect 'failures_per_min': expected METRIC=DELTA"),
        (("--effect", "speed=1"), "'speed' is not a metric of the claims"),
        (("--participants", "2,30"), "--participants 2: below the protocol's 3 groups"),
        (("--participants", "30,x"), "--participants '30,x': expected whole numbers"),
        (("--studies", "0"), "--studies must be at least 1"),
        (("--workers", "0"), "--workers must be at least 1"),
    ],
)
def test_bad_options_are_one_line_and_exit_2(
    pilot_export: Path, tmp_path: Path, capsys, extra: tuple[str, ...], named: str
):
    assert named in _refused(capsys, pilot_export, tmp_path / "out", *extra)


def test_a_pilot_without_a_metric_a_claim_needs_is_refused(tmp_path: Path, capsys):
    pilot = small_pilot(tmp_path / "pilot")
    (pilot / "responses.csv").unlink()
    err = _refused(capsys, pilot, tmp_path / "out")
    assert "the pilot has no satisfaction values in session 2" in err
    assert "'HCSF improves satisfaction compared with no filter'" in err


def test_a_pilot_with_a_group_of_one_is_refused(tmp_path: Path, capsys):
    pilot = small_pilot(tmp_path / "pilot", {"hcsf": 1, "lrsf": 3, "unassisted": 3})
    err = _refused(capsys, pilot, tmp_path / "out")
    assert "group 'hcsf' has 1 pilot participant; a pilot needs at least 2 per group" in err


def test_a_missing_pilot_folder_is_refused(tmp_path: Path, capsys):
    assert "does not exist" in _refused(capsys, tmp_path / "nowhere", tmp_path / "out")


def test_an_unreachable_cluster_is_refused_before_the_pilot_is_fitted(
    pilot_export: Path, tmp_path: Path, capsys
):
    import socket

    with socket.socket() as s:  # a loopback port nothing listens on (bound, then released)
        s.bind(("127.0.0.1", 0))
        address = f"127.0.0.1:{s.getsockname()[1]}"
    err = _refused(capsys, pilot_export, tmp_path / "out", "--ray", address)
    assert f"--ray {address}: no Ray cluster answers" in err
