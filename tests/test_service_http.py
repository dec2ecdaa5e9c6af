"""The scheduling service over HTTP on loopback: the case study end to end with 30 robot
clients, a kill -9 and restart from the journal, and the API under bad requests."""

from __future__ import annotations

import threading
import time
from collections import Counter

import httpx
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as hs

from fleet.config.io import load_scenario
from fleet.operations.run import run_scenario
from fleet.physical.dynamics import PointMass
from fleet.service.clients import run_clients
from fleet.service.feed import scenario_feed
from fleet.service.local import LOCAL_TOKEN as TOKEN
from fleet.service.local import journal_trajectories, serving, start, stop
from tests.conftest import ROOT
from tests.test_viewer import BROWSER, needs_browser

CASE = ROOT / "scenarios" / "case_study.yaml"


@pytest.fixture(scope="module")
def case():
    return load_scenario(CASE)


def _pm(sc):
    return PointMass(sc.dynamics.gain, sc.dynamics.stop_distance)


def _delivered_trips(parts):
    return Counter((d["item"], d["start"], d["goal"]) for k, d in parts.items()
                   if k.startswith("order:") and d["status"] == "delivered")


def test_case_study_over_http(case, tmp_path):
    """30 robot clients run the case study through the service: all 30 orders delivered, the
    trajectory checker finds every pair of robots apart in the reported moves, and the trips
    delivered are those of fleet run --policy dependency; Ctrl-C then stops the service cleanly."""
    journal = tmp_path / "case.journal"
    srv = start(journal, scale=40.0)
    try:
        st = run_clients(srv.url, TOKEN, 30, scenario_feed(case), seed=4,
                         speed_range=(0.8, 1.2), delay=0.2, max_seconds=240)
        metrics = httpx.get(f"{srv.url}/metrics", trust_env=False).text
    finally:
        err = stop(srv)
    # (stopped with robots' long-polls still open: they return, nothing is cancelled)
    assert srv.proc.returncode == 0 and "Traceback" not in err, err[-2000:]
    assert st.refusals == 0, st.refused
    assert st.final["orders"]["delivered"] == 30 and st.orders_sent == 30
    assert st.final["rejected_plans"] == 0
    got, traj = journal_trajectories(journal, _pm(case), case.layout.delivery, case.layout.cols)
    assert traj.collisions == 0 and traj.cell_order_violations == 0
    assert traj.min_separation >= 0.5
    ref = run_scenario(case, policy="dependency")
    assert _delivered_trips(got.parts) == Counter(
        (o.item, o.start, o.goal) for o in ref.orders.values())
    assert 'fleet_orders{status="delivered"} 30.0' in metrics
    assert "fleet_recompute_seconds_count" in metrics
    assert "fleet_journal_commit_seconds_count" in metrics
    assert st.final["commit_ms"]["n"] > 30 and st.final["commit_ms"]["p50"] > 0
    assert "fleet_recomputing_cycle_seconds_count" in metrics
    cyc, rec = st.final["recomputing_cycle_ms"], st.final["recompute_ms"]
    # (a cycle holds its recomputations, and may hold more than one)
    assert 0 < cyc["n"] <= rec["n"] and cyc["max"] >= rec["max"]


def test_a_crash_loses_no_order(case, tmp_path):
    """kill -9 of the service mid-run, restart with its journal: the clients carry on, every
    accepted order is delivered, and no command made two robots collide."""
    journal = tmp_path / "crash.journal"
    srv = start(journal, scale=40.0)
    out: dict[str, object] = {}

    def clients() -> None:
        out["stats"] = run_clients(srv.url, TOKEN, 30, scenario_feed(case), seed=2,
                                   max_seconds=300)

    th = threading.Thread(target=clients)
    th.start()
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        s = httpx.get(f"{srv.url}/api/state", trust_env=False).json()
        if s["orders"]["delivered"] >= 5 and s["moving"] > 0:
            break
        time.sleep(0.05)
    before = s["orders"]
    srv.kill()
    time.sleep(0.5)
    port = int(srv.url.rsplit(":", 1)[1])
    srv2 = start(journal, port=port, scale=40.0)
    try:
        th.join(300)
        assert not th.is_alive()
    finally:
        stop(srv2)
    st = out["stats"]
    assert before["delivered"] < 30  # the kill came mid-run
    assert st.refusals == 0, st.refused
    assert st.final["orders"]["delivered"] == 30
    got, traj = journal_trajectories(journal, _pm(case), case.layout.delivery, case.layout.cols)
    assert traj.collisions == 0 and traj.cell_order_violations == 0
    assert sum(1 for k in got.parts if k.startswith("order:")) == 30


BAD = [
    ("POST", "/api/orders", None, b'{"item": 12'),  # broken JSON
    ("POST", "/api/orders", "op", b'{"item": "12"}'),  # a string, not a number
    ("POST", "/api/orders", "op", b'{"item": 11}'),  # an aisle cell
    ("POST", "/api/orders", "op", b'{"item": 12, "extra": 1}'),
    ("POST", "/api/orders", "op", b"[1, 2, 3]"),
    ("POST", "/api/orders", "op", b'{"item": 1e400}'),
    ("POST", "/api/orders", "op", b"\xff\xfe\x00"),
    ("POST", "/api/orders", "op", b'{"item": 12, "start": -5}'),
    ("POST", "/api/orders", "op", b'{"item": ' + b"9" * 5000 + b"}"),
    ("POST", "/api/orders", "op", b"x" * 100_000),  # huge
    ("POST", "/api/orders", "wrong", b'{"item": 12}'),
    ("POST", "/api/orders", None, b'{"item": 12}'),  # no token
    ("POST", "/api/events", "op", b'{"kind": "box"}'),
    ("POST", "/api/events", "op", b'{"kind": "flood", "cell": 3}'),
    ("POST", "/api/events", "op", b'{"kind": "failure", "robot": 999}'),
    ("POST", "/api/events", "op", b'{"kind": "box", "cell": 0}'),
    ("POST", "/api/robots/0/register", "op", b"{}"),
    ("POST", "/api/robots/99999/register", "op", b"{}"),
    ("POST", "/api/robots/abc/register", "op", b"{}"),
    ("POST", "/api/robots/3/register", "op", b'{"speed": -1}'),
    ("POST", "/api/robots/3/register", "op", b'{"speed": "NaN"}'),
    ("GET", "/api/robots/3/command", "op", b""),  # the operator is not robot 3
    ("GET", "/api/robots/3/command", "r4", b""),  # robot 4 is not robot 3
    ("GET", "/api/robots/3/command?wait=1e999", "r3", b""),
    ("GET", "/api/robots/3/command?wait=-1", "r3", b""),
    ("POST", "/api/robots/3/reports", "r3", b'{"seq": 1, "x": 0, "y": 0}'),  # no such command
    ("POST", "/api/robots/3/reports", "r3", b'{"seq": 1, "x": "inf", "y": 0}'),
    ("POST", "/api/robots/3/reports", "r4", b'{"seq": 1, "x": 0, "y": 0}'),
    ("GET", "/api/orders/0", None, b""),
    ("GET", "/api/orders/123456", None, b""),
    ("GET", "/api/orders/xyz", None, b""),
    ("DELETE", "/api/state", None, b""),
    ("GET", "/nowhere", None, b""),
]


@pytest.fixture(scope="module")
def fuzzed(tmp_path_factory):
    with serving(tmp_path_factory.mktemp("fuzz") / "fuzz.journal") as srv:
        http = httpx.Client(base_url=srv.url, trust_env=False, timeout=30)
        tokens = {"op": TOKEN, "wrong": "not-the-token-at-all-000"}
        for r in (3, 4):
            got = http.post(f"/api/robots/{r}/register", json={"speed": 1.0},
                            headers={"Authorization": f"Bearer {TOKEN}"})
            assert got.status_code == 200
            tokens[f"r{r}"] = got.json()["token"]
        yield http, tokens


def _send(http, tokens, method, path, who, body):
    headers = {"content-type": "application/json"}
    if who is not None:
        headers["Authorization"] = f"Bearer {tokens[who]}"
    return http.request(method, path, content=body, headers=headers)


def test_bad_requests_get_a_4xx_naming_the_problem(fuzzed):
    http, tokens = fuzzed
    for method, path, who, body in BAD:
        got = _send(http, tokens, method, path, who, body)
        assert 400 <= got.status_code < 500, (method, path, body[:40], got.status_code)
        err = got.json()["error"]
        assert isinstance(err, str) and "\n" not in err and len(err) < 300


def test_a_streamed_body_too_large_and_a_bare_registration(fuzzed):
    """A body over the limit sent in chunks (no length declared) gets the same 413 as a
    declared one; a registration needs no body (its speed is 1 by default)."""
    http, tokens = fuzzed
    op = {"Authorization": f"Bearer {TOKEN}", "content-type": "application/json"}
    got = http.post("/api/orders", content=iter([b'{"item": 12, "zz": "' + b"x" * 20_000, b'"}']),
                    headers=op)
    assert got.status_code == 413 and "body over 16384 bytes" in got.json()["error"]
    got = http.post("/api/robots/5/register", headers=op)
    assert got.status_code == 200 and got.json()["robot"] == 5


def test_the_openapi_document_says_what_the_service_answers(fuzzed):
    """The served OpenAPI names the bearer tokens where they are needed, and documents the
    refusals in the shape they are sent (``{"error": ...}``, not FastAPI's ``detail``)."""
    http, tokens = fuzzed
    spec = http.get("/openapi.json").json()
    assert spec["components"]["securitySchemes"]["HTTPBearer"]["scheme"] == "bearer"
    assert "HTTPValidationError" not in spec["components"]["schemas"]
    for path, method in (("/api/orders", "post"), ("/api/events", "post"),
                         ("/api/robots/{r}/command", "get"), ("/api/robots/{r}/reports", "post")):
        op = spec["paths"][path][method]
        assert op["security"] == [{"HTTPBearer": []}], path
        for code in ("401", "403", "422", "503"):
            schema = op["responses"][code]["content"]["application/json"]["schema"]
            assert schema == {"$ref": "#/components/schemas/ErrorBody"}, (path, code)
    assert "security" not in spec["paths"]["/api/state"]["get"]
    got = _send(http, tokens, "POST", "/api/orders", "op", b'{"item": "12"}')
    assert set(got.json()) == set(spec["components"]["schemas"]["ErrorBody"]["properties"])
    # The docs' pages load their scripts from the service itself (no CDN: offline networks).
    for page in ("/docs", "/redoc"):
        html = http.get(page).text
        assert "cdn." not in html and "/static-offline-docs/" in html, page
    js = http.get("/static-offline-docs/swagger-ui-bundle.js")
    assert js.status_code == 200 and len(js.content) > 100_000


def test_a_token_with_non_ascii_characters_is_refused_not_a_500(fuzzed):
    """A bearer token with non-ASCII characters (UTF-8 bytes in the header) is a wrong token,
    403 with the error body: comparing it as text had raised TypeError inside the token check
    (a 500 and a traceback in the service's log)."""
    http, tokens = fuzzed
    for method, path in (("POST", "/api/orders"), ("GET", "/api/robots/3/command?wait=0"),
                         ("POST", "/api/robots/3/reports")):
        got = http.request(method, path, content=b'{"item": 33}',
                           headers={"content-type": "application/json",
                                    "Authorization": "Bearer héllo-token".encode()})
        assert got.status_code == 403, (path, got.status_code, got.text[:200])
        assert "token" in got.json()["error"]


def test_an_unregistered_robot_is_named(fuzzed):
    http, tokens = fuzzed
    for method, path in (("GET", "/api/robots/999/command"), ("POST", "/api/robots/6/reports")):
        got = _send(http, tokens, method, path, "r3", b'{"seq": 1, "x": 0, "y": 0}')
        assert got.status_code == 404, got.text
        assert got.json()["error"].startswith(f"robot {path.split('/')[3]} is not registered")


JSON = hs.recursive(hs.none() | hs.booleans() | hs.integers() | hs.floats() | hs.text(max_size=20),
                    lambda kids: hs.lists(kids, max_size=4)
                    | hs.dictionaries(hs.sampled_from(["item", "start", "goal", "kind", "cell",
                                                       "robot", "seq", "x", "y", "speed",
                                                       "failed", "started", "zz"]), kids,
                                      max_size=5), max_leaves=12)
PATHS = ["/api/orders", "/api/events", "/api/robots/3/register", "/api/robots/3/reports",
         "/api/robots/4/reports", "/api/robots/3/command?wait=0", "/api/orders/1", "/api/state",
         "/api/robots/77/register", "/api/robots/-3/reports"]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(method=hs.sampled_from(["GET", "POST", "PUT"]), path=hs.sampled_from(PATHS),
       who=hs.sampled_from([None, "op", "wrong", "r3", "r4"]),
       body=JSON.map(lambda v: __import__("json").dumps(v).encode()) | hs.binary(max_size=64))
def test_random_requests_never_get_a_5xx(fuzzed, method, path, who, body):
    http, tokens = fuzzed
    got = _send(http, tokens, method, path, who, body)
    assert got.status_code < 500, (method, path, who, body[:60], got.status_code, got.text[:200])
    if got.status_code >= 400:
        assert "error" in got.json()


def test_the_service_keeps_serving_after_the_fuzzing(fuzzed):
    http, tokens = fuzzed
    ok = http.post("/api/orders", json={"item": 12}, headers={"Authorization": f"Bearer {TOKEN}"})
    assert ok.status_code == 202
    oid = ok.json()["order"]
    assert http.get(f"/api/orders/{oid}").json()["order"] == oid
    assert http.get("/api/state").status_code == 200


@needs_browser
def test_the_live_page_draws_robots_moving(case, tmp_path):
    """The live page in headless Chromium: robots drawn in colour, moving as reports arrive."""
    import json
    import re
    import subprocess

    with serving(tmp_path / "live.journal", scale=10.0) as srv:
        th = threading.Thread(target=run_clients, args=(srv.url, TOKEN, 30, scenario_feed(case)),
                              kwargs={"max_seconds": 12})
        th.start()
        try:
            time.sleep(2)
            got = subprocess.run(
                [BROWSER, "--headless", "--no-sandbox", "--disable-gpu",
                 "--virtual-time-budget=10000", f"--user-data-dir={tmp_path / 'profile'}",
                 "--dump-dom", f"{srv.url}/#selftest"],
                capture_output=True, text=True, timeout=120)
        finally:
            th.join(120)
    m = re.search(r'<pre id="probe">([^<]*)</pre>', got.stdout)
    assert m, f"the page wrote no probe (exit {got.returncode}): {got.stderr[-500:]}"
    p = json.loads(m.group(1))
    assert p["states"] >= 3 and p["drawn"] > 0 and p["moved"] > 0
    r, g, b, _ = p["pixel"]
    assert max(r, g, b) - min(r, g, b) > 40  # a robot's colour, not an aisle or a shelf
