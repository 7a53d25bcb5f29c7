"""A normal install works from any folder: the wheel carries the migrations and the default
protocol (the top-level migrations/ and study_protocol/, mapped into it by setup.py, no copy
in the tree), and `hcsf db upgrade`, `protocol check` and `demo` run from it. An editable
install reads the same two folders of its source tree, from any folder too.

The wheel is built from a copy of the source and installed into a fresh venv. To stay fast
and offline, the venv sees the third-party packages of the interpreter running the tests
through a .pth file (a plain path: the editable hcsf's import hook in that folder is not run),
and the test checks that `hcsf` is imported from the wheel.
"""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SOURCE = ("pyproject.toml", "setup.py", "README.md", "platform", "analysis", "study_protocol",
          "migrations")  # fmt: skip
WHERE_FROM = """
import hcsf, hcsf_analysis
from hcsf.protocol import default_protocol_dir
from hcsf.store.migrate import migrations_dir
for path in (hcsf.__file__, hcsf_analysis.__file__, migrations_dir(), default_protocol_dir()):
    print(path)
"""  # where the installed code, migrations and default protocol are read from
JUNK = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build", "dist")


def _run(args: list[str], cwd: Path, env: dict[str, str]) -> str:
    """Run a command; fail with its output unless it exits 0; return its stdout."""
    done = subprocess.run(args, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, f"{' '.join(args)} exited {done.returncode}:\n{done.stderr}"
    return done.stdout


def _clean_env(data_dir: Path) -> dict[str, str]:
    """The environment of a lab PC: no source tree on the path, no HCSF_* overrides."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("HCSF_", "PYTHON"))}
    env.update(PYTHONNOUSERSITE="1", PYTHONDONTWRITEBYTECODE="1", HCSF_DATA_DIR=str(data_dir))
    return env


def _third_party_dirs() -> list[str]:
    """The running interpreter's site-packages (the project's .venv in CI)."""
    paths = [*site.getsitepackages(), sysconfig.get_path("purelib"), sysconfig.get_path("platlib")]
    return list(dict.fromkeys(p for p in paths if Path(p).is_dir()))


PIP = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input"]


def _copy_source(root: Path) -> Path:
    """A copy of what the build reads (no build outputs, no caches); returns its folder."""
    src = root / "src"
    src.mkdir()
    for name in SOURCE:
        item = REPO_ROOT / name
        if item.is_dir():
            shutil.copytree(item, src / name, ignore=JUNK)
        else:
            shutil.copy2(item, src / name)
    return src


def _fresh_venv(prefix: Path, env: dict[str, str]) -> Path:
    """A new venv that sees the running interpreter's third-party packages; returns its python."""
    venv.create(prefix, with_pip=False)
    python = prefix / "bin" / "python"
    purelib = _run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"], prefix, env
    ).strip()
    (Path(purelib) / "zz_third_party.pth").write_text("\n".join(_third_party_dirs()) + "\n")
    return python


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv with the project's wheel installed; returns the venv folder."""
    root = tmp_path_factory.mktemp("install")
    src = _copy_source(root)
    env = _clean_env(root / "data")
    build = ["wheel", "--no-deps", "--no-build-isolation", "-w", str(root / "dist"), str(src)]
    _run([*PIP, *build], root, env)
    (wheel,) = (root / "dist").glob("hcsf_study-*.whl")
    prefix = root / "venv"
    python = _fresh_venv(prefix, env)
    _run([*PIP, "--python", str(python), "install", "--no-deps", "--no-index", str(wheel)], root,
         env)  # fmt: skip
    return prefix


def test_the_protocol_and_the_migrations_have_one_copy_at_the_top() -> None:
    """The card's layout: study_protocol/ and migrations/ at the top, none inside the package."""
    assert (REPO_ROOT / "study_protocol" / "protocol.toml").is_file()
    assert (REPO_ROOT / "migrations" / "env.py").is_file()
    inside = [
        p for p in (REPO_ROOT / "platform").rglob("*") if p.name in ("study_protocol", "migrations")
    ]
    assert inside == []
    assert not list((REPO_ROOT / "platform").rglob("protocol.toml"))


@pytest.mark.slow
def test_the_wheel_runs_from_any_folder(installed: Path, tmp_path: Path) -> None:
    elsewhere = tmp_path / "lab"
    elsewhere.mkdir()
    env = _clean_env(tmp_path / "data")
    python, hcsf = str(installed / "bin" / "python"), str(installed / "bin" / "hcsf")
    where = _run([python, "-c", WHERE_FROM], elsewhere, env).splitlines()
    site_packages = installed.resolve() / "lib"
    assert all(Path(p).resolve().is_relative_to(site_packages) for p in where), where
    assert not any(Path(p).resolve().is_relative_to(REPO_ROOT) for p in where), where

    out = _run([hcsf, "db", "upgrade"], elsewhere, env)
    assert "study.sqlite" in out and out.strip().endswith("None -> " + _head(python, env, tmp_path))
    out = _run([hcsf, "protocol", "check"], elsewhere, env)
    assert out.startswith("protocol ") and " ok: conditions hcsf, lrsf, unassisted;" in out
    out = _run([hcsf, "demo", "--participants", "12"], elsewhere, env)
    assert "(12 participants)" in out
    export = Path(out.split("export: ")[1].split(" (")[0])
    assert (export / "participants.csv").read_text().count("\n") == 13
    web = "from hcsf.web.app import HERE; print(sorted(p.name for p in HERE.glob('*/*.*')))"
    shipped = _run([python, "-c", web], elsewhere, env)
    assert (
        "tablet.html" in shipped and "style.css" in shipped
    )  # the web app's pages are in the wheel
    assert list(elsewhere.iterdir()) == []  # nothing written where the command was run


@pytest.mark.slow
def test_the_wheel_takes_a_labs_own_protocol(installed: Path, tmp_path: Path) -> None:
    env = _clean_env(tmp_path / "data")
    python, hcsf = str(installed / "bin" / "python"), str(installed / "bin" / "hcsf")
    code = "from hcsf.protocol import packaged_protocol_dir as p; print(p())"
    packaged = _run([python, "-c", code], tmp_path, env).strip()
    own = tmp_path / "own_protocol"
    shutil.copytree(packaged, own)
    text = (own / "protocol.toml").read_text(encoding="utf-8")
    study_id = text.split('id = "')[1].split('"')[0]
    (own / "protocol.toml").write_text(text.replace(study_id, "lab-pilot", 1), encoding="utf-8")
    out = _run([hcsf, "--protocol", str(own), "protocol", "check"], tmp_path, env)
    assert out.startswith("protocol lab-pilot ok")
    out = _run([hcsf, "protocol", "check"], tmp_path, {**env, "HCSF_PROTOCOL_DIR": str(own)})
    assert out.startswith("protocol lab-pilot ok")
    out = _run([hcsf, "protocol", "check"], tmp_path, env)
    assert out.startswith(f"protocol {study_id} ok")


@pytest.mark.slow
def test_an_editable_install_reads_the_top_level_folders_from_any_folder(tmp_path: Path) -> None:
    src = _copy_source(tmp_path)
    env = _clean_env(tmp_path / "data")
    python = _fresh_venv(tmp_path / "venv", env)
    _run([*PIP, "--python", str(python), "install", "--no-deps", "--no-index",
          "--no-build-isolation", "-e", str(src)], tmp_path, env)  # fmt: skip
    elsewhere = tmp_path / "lab"
    elsewhere.mkdir()
    where = [Path(p) for p in _run([str(python), "-c", WHERE_FROM], elsewhere, env).splitlines()]
    assert where == [src / "platform" / "hcsf" / "__init__.py",
                     src / "analysis" / "hcsf_analysis" / "__init__.py",
                     src / "migrations", src / "study_protocol"]  # fmt: skip
    hcsf = str(tmp_path / "venv" / "bin" / "hcsf")
    out = _run([hcsf, "db", "upgrade"], elsewhere, env)
    assert out.strip().endswith("None -> " + _head(str(python), env, elsewhere))
    assert _run([hcsf, "protocol", "check"], elsewhere, env).startswith("protocol ")
    assert list(elsewhere.iterdir()) == []


def _head(python: str, env: dict[str, str], cwd: Path) -> str:
    """The newest revision the installed migrations hold."""
    code = "from hcsf.store.migrate import head_revision; print(head_revision())"
    return _run([python, "-c", code], cwd, env).strip()
