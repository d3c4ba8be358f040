"""The worked third-party plugin: pip-installs, is listed, passes its contract, runs from a config."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "mobilize-example-gantry"


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """Install the example into a private folder (not the project's venv) and put it on the path."""
    target = tmp_path_factory.mktemp("site")
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
         "--target", str(target), str(EXAMPLE)],
        check=True, cwd=tmp_path_factory.mktemp("build"),
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(target), os.environ.get("PYTHONPATH", "")]))
    return env


def mobilize(env, *args, timeout=240):
    return subprocess.run([sys.executable, "-m", "core.cli", *args], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def test_listed_with_its_entry_point_origin(installed):
    out = mobilize(installed, "plugins", "list", "--kind", "embodiments")
    assert out.returncode == 0, out.stderr
    assert "toy_gantry" in out.stdout and "entry point" in out.stdout


def test_passes_its_contract_suite(installed):
    out = mobilize(installed, "plugins", "check", "toy_gantry")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "embodiments / toy_gantry" in out.stdout and "controllers / gantry_servo" in out.stdout
    assert "FAILED" not in out.stdout and "all contract checks passed" in out.stdout


def test_runs_from_a_config(installed, tmp_path):
    out = mobilize(installed, "run", str(EXAMPLE / "gantry_reach.toml"), "--output", str(tmp_path))
    assert out.returncode == 0, out.stdout + out.stderr
    assert "reach on toy_gantry" in out.stdout
    assert (tmp_path / "episode_000.mcap").is_file()


def test_not_visible_without_installing():
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    out = mobilize(env, "plugins", "check", "toy_gantry")
    assert out.returncode == 2 and "no plugin named 'toy_gantry'" in out.stderr
