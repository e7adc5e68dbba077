"""The README's *Write your own follower*, done as written, so it cannot rot: a fresh virtual environment
that sees quadpath, the example package (examples/quadpath-example) installed the README's way,
``quadpath list`` showing it with its parameters, ``quadpath fly`` flying it by its registered names
and by ``module:attr``, and the example's own tests passing with the installed pytest plugin.

Nothing is downloaded: the venv has ``--system-site-packages`` (quadpath's dependencies, pip and
setuptools), every install is ``--no-deps --no-build-isolation --no-index``, and ``PYTHONPATH`` is this
checkout, so the code that runs is the code under test."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import guidance

pytestmark = pytest.mark.integration

ROOT = Path(guidance.__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "quadpath-example"
PACKAGES = ("quadpath_interfaces", "sitl", "autopilot", "guidance", "tools")
INSTALL_TIMEOUT_S = 300
FLIGHT_TIMEOUT_S = 900


class Venv:
    def __init__(self, folder: Path):
        self.folder = folder
        self.bin = folder / "bin"
        self.python = self.bin / "python"
        self.env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
        self.env.pop("PYTHONHOME", None)

    def run(self, *args, timeout: float, cwd: Path = ROOT) -> subprocess.CompletedProcess:
        return subprocess.run([str(a) for a in args], cwd=cwd, env=self.env, capture_output=True, text=True,
                              timeout=timeout, stdin=subprocess.DEVNULL)

    def can_build_wheels(self) -> bool:
        """pip's editable builds with setuptools < 70.1 need the ``wheel`` package beside it."""
        probe = ("import setuptools, importlib.util as u; "
                 "v = tuple(int(p) for p in setuptools.__version__.split('.')[:2]); "
                 "raise SystemExit(0 if v >= (70, 1) or u.find_spec('wheel') else 1)")
        return self.run(self.python, "-c", probe, timeout=60).returncode == 0

    def install_editable(self, project: Path) -> None:
        """The README's ``pip install -e``, offline.  Where the machine has no ``wheel`` for pip's build
        (a fresh machine with setuptools < 70.1 and no network), setuptools' own ``develop`` installs the
        same metadata (entry points, console scripts) from the same pyproject.toml."""
        if self.can_build_wheels():
            done = self.run(self.python, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--no-index",
                            "-e", project, timeout=INSTALL_TIMEOUT_S)
        else:
            done = self.run(self.python, "-c", "from setuptools import setup; setup()", "develop", "--no-deps",
                            timeout=INSTALL_TIMEOUT_S, cwd=project)
        assert done.returncode == 0, f"installing {project} failed:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}"


@pytest.fixture(scope="module")
def venv(tmp_path_factory) -> Venv:
    folder = tmp_path_factory.mktemp("example-venv")
    v = Venv(folder / "venv")
    made = subprocess.run([sys.executable, "-m", "venv", "--without-pip", "--system-site-packages", str(v.folder)],
                          capture_output=True, text=True, timeout=INSTALL_TIMEOUT_S)
    assert made.returncode == 0, made.stderr
    # quadpath in the venv as a user has it (`pip install quadpath`): its `quadpath` script and this
    # checkout's metadata (entry points, pytest11).  Installed from a copy, so nothing is written into
    # the checkout; the code still runs from the checkout (PYTHONPATH).
    source = folder / "quadpath-src"
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, source / name)
    for package in PACKAGES:
        shutil.copytree(ROOT / package, source / package,
                        ignore=shutil.ignore_patterns("__pycache__", "*.egg-info", "*.pyc"))
    v.install_editable(source)
    v.install_editable(EXAMPLE)  # the README's `pip install -e examples/quadpath-example`
    assert (v.bin / "quadpath").exists()
    return v


def test_quadpath_list_shows_the_example_with_its_parameters(venv):
    done = venv.run(venv.bin / "quadpath", "list", timeout=120)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    follower = next(line for line in lines if line.strip().startswith("example-pursuit"))
    assert "[from quadpath-example]" in follower and "velocity-altitude-yaw" in follower
    path = next(line for line in lines if line.strip().startswith("trefoil"))
    assert "[from quadpath-example]" in path and "periodic" in path
    for name in ("lookahead_m", "speed_mps", "size_m", "height_m"):
        assert any(line.split()[:1] == [name] for line in lines), f"{name} not listed:\n{done.stdout}"


@pytest.mark.parametrize("follower, path, ends", [
    ("example-pursuit", "trefoil", ["--start", "hover", "--finish", "hover"]),  # the paper's start and end
    ("quadpath_example.follower:Pursuit", "quadpath_example.paths:make_trefoil", []),
], ids=["registered-names", "module-attr"])
def test_quadpath_fly_flies_the_example(venv, tmp_path, follower, path, ends):
    out = tmp_path / "metrics.json"
    done = venv.run(venv.bin / "quadpath", "fly", "--follower", follower, "--path", path, "--laps", "1", *ends,
                    "--json", out, "--out", tmp_path / "run", timeout=FLIGHT_TIMEOUT_S)
    assert done.returncode == 0, f"{done.stdout}\n{done.stderr[-3000:]}"
    m = json.loads(out.read_text())
    assert m["completed"] is True and m["failure"] is None
    assert m["follower"] == follower and m["path"] == path
    assert len(m["laps"]) == 1
    assert m["max_distance_m"] < 0.4 and m["mean_distance_m"] < 0.25  # measured 0.24 and 0.13 m
    assert m["follower_params"]["lookahead_m"] == 0.6
    assert m["path_spec"]["params"]["size_m"] == 2.0 and m["path_spec"]["params"]["height_m"] == 0.15
    assert ("takeoff" in m["events_s"], "land" in m["events_s"]) == ((not ends,) * 2)


def test_the_examples_own_tests_pass_with_the_installed_pytest_plugin(venv):
    """``quadpath_stack`` comes from the entry point ``pytest11`` alone: no conftest reaches the example."""
    done = venv.run(venv.python, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--basetemp",
                    venv.folder.parent / "example-tests", timeout=FLIGHT_TIMEOUT_S, cwd=EXAMPLE)
    assert done.returncode == 0, f"{done.stdout[-5000:]}\n{done.stderr[-3000:]}"
    assert "2 passed" in done.stdout
