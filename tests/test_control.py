"""The controller's parts (fleet.operations.control): reconfiguration as a function of the
fleet's state and the change, and the world using only the controller's public surface.

Oracles: the independent verifier (every plan the recomputation returns must pass it, with the
box as an obstacle), a deep copy of the state (the same state and change give the same plan),
and the world's source (no private controller member is touched).
"""

from __future__ import annotations

import ast
import copy
import inspect

from fleet.config.io import SCENARIO_DIR, load_scenario
from fleet.operations import world
from fleet.operations.control import Change, Controller, FleetState, Recorder, recompute
from fleet.operations.control.remodel import PathCache
from fleet.supervision.verify import verify_supervisor

CASE = load_scenario(SCENARIO_DIR / "case_study.yaml")


def _state() -> FleetState:
    state = FleetState(CASE.layout, lambda: 1.0)
    for task in CASE.batches[0].tasks:
        state.add_robot(task, 0.0)
    return state


def _plan(state: FleetState, change: Change):
    out = recompute(state, change, None, None, paths=PathCache(CASE.layout),
                    recorder=Recorder(), mode="default", seed=0)
    assert out.sup is not None
    return out.sup


def test_recompute_is_a_function_of_state_and_change():
    """From the fleet's state alone (no controller), a box on the case study's cell 54: the
    plan passes the verifier with the box as an obstacle, avoids the cell, and the same state
    and change give the same plan."""
    state = _state()
    state.boxes.add(54)
    twin = copy.deepcopy(state)
    change = Change(0.0, "box on 54", 54)
    sup = _plan(state, change)
    assert verify_supervisor(sup, layout=CASE.layout, blocked={54}).ok
    assert all(54 not in m.cell_set() for m in sup.models)
    again = _plan(twin, change)
    assert (again.plan, again.rounds) == (sup.plan, sup.rounds)
    # The state records each robot's automaton of the plan it adopted.
    assert all(state.robots[m.robot].model is m for m in sup.models)


def test_recompute_records_one_recomputation():
    state = _state()
    rec = Recorder()
    recompute(state, Change(3.0, "batch of 10 tasks"), None, None,
              paths=PathCache(CASE.layout), recorder=rec, mode="default", seed=0)
    (r,) = rec.recomputations
    assert (r.time, r.cause, r.robots) == (3.0, "batch of 10 tasks", len(CASE.batches[0].tasks))
    assert r.outcome == "ok"


def test_the_world_uses_only_the_controllers_public_surface():
    """Every attribute the world reads off its controller is public and is a method or a
    read-only property of :class:`Controller`."""
    tree = ast.parse(inspect.getsource(world))
    used = {node.attr for node in ast.walk(tree)
            if isinstance(node, ast.Attribute) and (
                (isinstance(node.value, ast.Attribute) and node.value.attr == "ctrl")
                or (isinstance(node.value, ast.Name) and node.value.id == "ctrl"))}
    assert used, "the world's controller is not found under the name ctrl"
    assert not {a for a in used if a.startswith("_")}
    for a in used:
        member = inspect.getattr_static(Controller, a, None)
        assert callable(member) or isinstance(member, property), a
