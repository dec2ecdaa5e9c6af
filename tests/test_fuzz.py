"""Fuzzing the command line (issue 11, item 5): hypothesis mutates valid scenarios and
arguments; every outcome is a documented exit code, never a traceback, and a bad input is one
line on standard error.

Each example edits one value of a shipped scenario (or removes it) and runs ``fleet
supervise`` on it, or ``fleet montecarlo`` on a short world with a mutated ``--set``; a
hypothesis deadline bounds the time of each, and the process's peak resident memory stays under
:data:`MEMORY_MB` (read after each example; tracemalloc made the suite ten times slower). ``FLEET_FUZZ_EXAMPLES=5000 pytest
tests/test_fuzz.py`` fuzzes longer.
"""

from __future__ import annotations

import os
import resource
import sys
from pathlib import Path

import yaml
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from cli import main
from fleet.config.io import SCENARIO_DIR

CODES = {0, 1, 2, 3}
MEMORY_MB = 2048
"""The test process's peak resident memory allowed (it holds a few hundred MB; an alias bomb or
a huge size expanded would take gigabytes)."""
EXAMPLES = int(os.environ.get("FLEET_FUZZ_EXAMPLES", "60"))
SETTINGS = settings(max_examples=EXAMPLES, deadline=20_000, derandomize=False,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])

# Values a user (or a damaged file) might put anywhere.
VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**20), 10**20), st.integers(-3, 80),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
    st.lists(st.integers(-5, 80), max_size=4),
    st.dictionaries(st.text(max_size=6), st.integers(-5, 80), max_size=2),
    st.sampled_from(["", "..", "../../x", "/etc/passwd", "nan", "-inf", "1e999", "0x10"]),
)


def _leaves(node: object, path: tuple = ()) -> list[tuple]:
    """Every path into ``node`` (keys and indices), containers included."""
    out = [path] if path else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _leaves(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _leaves(v, (*path, i))
    return out


def _mutate(data: dict, path: tuple, value: object, delete: bool) -> dict:
    import copy

    data = copy.deepcopy(data)
    node = data
    for k in path[:-1]:
        node = node[k]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


def _run(argv: list[str]) -> int:
    """``fleet ARGV``, the process's peak memory bounded afterwards."""
    code = main(argv)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB (bytes on macOS)
    peak_mb = peak / 2**20 if sys.platform == "darwin" else peak / 2**10
    assert peak_mb < MEMORY_MB, f"{peak_mb:.0f} MB at the peak after {argv}"
    return code


def _outcome(capsys, code: int) -> None:
    err = capsys.readouterr().err
    assert code in CODES, (code, err[-400:])
    assert "Traceback" not in err, err[-1000:]
    if code == 2:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert len(lines) == 1, err[-1000:]
        assert len(lines[0]) < 600
    event(f"exit {code}")


CASE = yaml.safe_load((SCENARIO_DIR / "case_study.yaml").read_text())
CASE_PATHS = _leaves(CASE)


@SETTINGS
@given(st.sampled_from(CASE_PATHS), VALUES, st.booleans())
def test_supervise_on_a_mutated_case_study(tmp_path_factory, capsys, path, value, delete):
    folder = Path(tmp_path_factory.mktemp("fz"))
    scenario = folder / "s.yaml"
    scenario.write_text(yaml.safe_dump(_mutate(CASE, path, value, delete)))
    _outcome(capsys, _run(["supervise", str(scenario), "--time-limit", "5"]))


DAY = str(SCENARIO_DIR / "baseline_day.yaml")
WORLD_KEYS = ["world.horizon", "world.fleet", "world.arrival_rate", "world.box_rate",
              "world.failure_rate", "world.return_mean", "world.batching_window",
              "world.time_unit_seconds", "world.items", "world.abc", "world.rate_table",
              "world.popularity", "world.colour", "dynamics.gain", "name", "layout.map"]
SMALL = st.one_of(VALUES, st.integers(0, 12), st.floats(0, 50))


@settings(SETTINGS, max_examples=max(1, EXAMPLES * 2 // 3))
@given(st.sampled_from(WORLD_KEYS), SMALL.map(lambda v: yaml.safe_dump(v).strip()
                                               .removesuffix("...").strip()))
def test_montecarlo_with_a_mutated_override(tmp_path_factory, capsys, key, text):
    value = yaml.safe_load(text)
    # A valid long horizon is a long run, not a hang (the world's size limits bound it).
    assume(not (key == "world.horizon" and isinstance(value, int | float)
                and not isinstance(value, bool) and 600 < value <= 1e9))
    out = Path(tmp_path_factory.mktemp("mc")) / "out"
    code = _run(["montecarlo", DAY, "--runs", "1", "--out", str(out), "--set",
                 "world.horizon=60", "--set", "world.fleet=4", "--set", f"{key}={text}"])
    _outcome(capsys, code)
    if code == 2:
        assert not out.exists()  # nothing half-written


ARG = st.one_of(st.integers(-(10**25), 10**25).map(str), st.floats().map(str), st.text(max_size=10),
                st.sampled_from(["0", "-1", "nan", "inf", "1e-300", "", "x.gen", "d/x.gen",
                                 "nodir/x.dot", "..", "/", "faithful", "local", "pibt"]))
OPTIONS = ["--mode", "--d-scope", "--search", "--seed", "--batches", "--max-states",
           "--time-limit", "--export"]
FLAGS = ["--no-back-off", "--verify", "--monolithic", "--bogus"]


@settings(SETTINGS, max_examples=EXAMPLES)
@given(st.lists(st.tuples(st.sampled_from(OPTIONS), ARG), max_size=4),
       st.lists(st.sampled_from(FLAGS), max_size=2, unique=True))
def test_supervise_with_mutated_arguments(tmp_path_factory, capsys, monkeypatch, options, flags):
    monkeypatch.chdir(tmp_path_factory.mktemp("args"))
    argv = ["supervise", str(SCENARIO_DIR / "case_study.yaml"), "--time-limit", "5"]
    for opt, value in options:
        argv += [opt, value]
    _outcome(capsys, _run([*argv, *flags]))
