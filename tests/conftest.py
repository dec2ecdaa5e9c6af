"""Shared fixtures and helpers for the tests."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

from fleet.models.layout import Layout, parse_ascii

# Property tests: 300 examples by default; HYPOTHESIS_PROFILE=deep for a long soak run.
settings.register_profile("default", max_examples=300)
settings.register_profile("deep", max_examples=5000)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

# A plan that fails the controller's pre-execution check raises instead of holding the robots,
# so that no test can pass over an unsafe plan (fleet/operations/controller.py, Controller.plan_is_safe).
os.environ["FLEET_STRICT"] = "1"

ROOT = Path(__file__).resolve().parent.parent
MOVINGAI = ROOT.parent / "shared" / "benchmarks" / "movingai"
CASE_ROWS = [
    "..........",
    ".##.##.##.",
    "..........",
    ".##.##.##.",
    "..........",
    ".##.##.##.",
    "..........",
]


@pytest.fixture
def case_layout() -> Layout:
    return parse_ascii(CASE_ROWS, name="case")


def movingai_file(name: str) -> Path:
    """A MovingAI benchmark file, or skip if the shared folder is not beside the repo."""
    p = MOVINGAI / name
    if not p.is_file():
        pytest.skip(f"{p} not available")
    return p
