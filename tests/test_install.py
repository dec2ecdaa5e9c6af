"""A normal (non-editable) install carries the scenarios: fleet run works from any folder."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_a_wheel_install_runs_the_case_study_from_another_folder(tmp_path):
    # The wheel is built from a copy of the checkout (a build leaves build/ behind) as pip
    # builds any project (isolated, with the build backend from the index); the venv takes the
    # dependencies from this interpreter's packages, fleet only from the wheel.
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, symlinks=True, ignore=shutil.ignore_patterns(
        ".git", "build", "*.egg-info", "__pycache__", ".mypy_cache", ".ruff_cache",
        ".pytest_cache", ".hypothesis"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(src),
                    "-w", str(tmp_path / "dist")],
                   check=True, capture_output=True, timeout=600)
    wheel = next((tmp_path / "dist").glob("fleet-*.whl"))
    env_dir = tmp_path / "venv"
    venv.create(env_dir, system_site_packages=True, with_pip=True)
    py = env_dir / "bin" / "python"
    subprocess.run([py, "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
                   check=True, capture_output=True, timeout=600)
    away = tmp_path / "elsewhere"
    away.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    where = subprocess.run([py, "-c", "import fleet, cli; print(fleet.__file__, cli.__file__)"],
                           cwd=away, env=env, check=True, capture_output=True, text=True).stdout
    assert str(env_dir) in where and str(ROOT) not in where, where
    fleet = env_dir / "bin" / "fleet"
    got = subprocess.run([fleet, "run", "--no-animation", "--out", "out"], cwd=away, env=env,
                         capture_output=True, text=True, timeout=600)
    assert got.returncode == 0, got.stderr[-2000:]
    assert (away / "out" / "summary.json").is_file()
    listing = subprocess.run([fleet, "scenarios"], cwd=away, env=env, capture_output=True,
                             text=True, check=True).stdout
    assert "case_study" in listing and "large_warehouse" in listing
