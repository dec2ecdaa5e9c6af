"""The oracle assertion shared by the property tests: iSupCon against libFAUDES and the verifier."""

from __future__ import annotations

from collections.abc import Sequence

from hypothesis import event

from fleet.errors import NoSupervisorError
from fleet.models.automaton import RobotModel
from fleet.models.layout import Layout
from fleet.supervision.isupcon import isupcon
from fleet.supervision.monolithic import included_in, monolithic_supervisor
from fleet.supervision.supervisor import Supervisor
from fleet.supervision.verify import verify_supervisor

__all__ = ["agrees_with_libfaudes"]


def agrees_with_libfaudes(models: Sequence[RobotModel], layout: Layout) -> Supervisor | None:
    """Assert that iSupCon finds a supervisor exactly when libFAUDES's is non-empty, and that the
    one it finds passes the verifier and is included in libFAUDES's; returns it (None: none)."""
    mono = monolithic_supervisor(models)
    try:
        sup = isupcon(models)
    except NoSupervisorError as exc:
        event("infeasible")
        assert mono.empty, f"iSupCon says infeasible ({exc}) but libFAUDES found {mono.states} states"
        return None
    assert not mono.empty, "iSupCon found a supervisor where libFAUDES's is empty"
    event("feasible, core search" if sup.stats.core else "feasible, certified from the start")
    rep = verify_supervisor(sup, layout=layout)
    assert rep.ok, rep.problems
    assert included_in(sup, mono)
    return sup
