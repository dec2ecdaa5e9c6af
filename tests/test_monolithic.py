"""iSupCon against the monolithic supremal supervisor (libFAUDES) on small random warehouses."""

from __future__ import annotations

from hypothesis import HealthCheck, assume, given, settings

from fleet.errors import BudgetExceededError, FleetError, NoSupervisorError
from fleet.models.batch import build_models
from fleet.supervision.isupcon import isupcon
from fleet.supervision.monolithic import included_in, monolithic_supervisor
from fleet.supervision.verify import verify_supervisor
from fleet.types import Task
from tests.oracle import agrees_with_libfaudes
from tests.strategies import instances


def _models(lay, tasks):
    try:
        return build_models(lay, tasks)
    except FleetError:
        assume(False)
        raise


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(instances())
def test_default_mode_agrees_with_libfaudes(inst):
    lay, tasks = inst
    models = _models(lay, tasks)
    agrees_with_libfaudes(models, lay)


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(instances())
def test_faithful_mode_is_included_in_libfaudes(inst):
    """Both readings' supervisors are safe and within the supremal one; the local reading
    (with its memo of dead states) finds one exactly when libFAUDES's is non-empty."""
    lay, tasks = inst
    models = _models(lay, tasks)
    mono = monolithic_supervisor(models)
    for scope in ("global", "local"):
        try:
            sup = isupcon(models, mode="faithful", d_scope=scope, max_states=50_000)
        except NoSupervisorError as exc:
            # The local reading is exhaustive: its "no supervisor" is a proof.
            if scope == "local":
                assert mono.empty, str(exc)
            continue
        except BudgetExceededError:
            # The local reading with its memo explores each state once: it ends on instances
            # this small (the printed reading may loop).
            assert scope == "global"
            continue
        assert not mono.empty
        assert verify_supervisor(sup, layout=lay).ok
        assert included_in(sup, mono)


def test_libfaudes_is_maximally_permissive(case_layout):
    tasks = [Task(1, 7, 70, 32), Task(2, 3, 64, 12)]
    models = build_models(case_layout, tasks)
    mono = monolithic_supervisor(models)
    sup = isupcon(models)
    assert included_in(sup, mono)
    assert mono.states > sup.num_states  # the monolithic supervisor allows every safe order
    assert mono.plant_states >= mono.states
