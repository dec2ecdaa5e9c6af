"""fleet serve and fleet robots refuse bad input in one line (exit 2), before serving."""

from __future__ import annotations

import socket

import pytest

import fleet.service.clients as clients
from cli import main
from fleet.config.io import load_scenario
from fleet.service.server import Service
from tests.conftest import ROOT

TOKEN = "a-good-operator-token-42"


def _err(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("fleet: error: "), err
    return err[0]


@pytest.mark.parametrize("argv, says", [
    (["serve", "--token", "short"], "16 to 200 printable characters"),
    (["serve", "--token", TOKEN, "--journal", "/no/such/folder/j"], "does not exist"),
    (["serve", "--token", TOKEN, "--port", "0"], "expected a whole number from 1"),
    (["serve", "--token", TOKEN, "--time-scale", "nan"], "expected a finite number"),
    (["serve", "--token", TOKEN, "--host", "203.0.113.9"], "cannot listen there"),
    (["robots", "ftp://127.0.0.1:1", "--token", TOKEN], "expected http://HOST:PORT"),
    (["robots", "http://127.0.0.1:1"], "the operator token of the service is needed"),
    (["robots", "http://127.0.0.1:1", "--token", TOKEN, "--speed-min", "2",
      "--speed-max", "1"], "need 0 < min <= max"),
])
def test_bad_arguments(argv, says, capsys, monkeypatch):
    monkeypatch.delenv("FLEET_TOKEN", raising=False)
    assert main(argv) == 2
    assert says in _err(capsys)


def test_a_port_in_use(capsys):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["serve", "--token", TOKEN, "--port", str(port)]) == 2
    assert "cannot listen there" in _err(capsys)


def test_a_journal_of_another_scenario(tmp_path, capsys):
    journal = tmp_path / "j.journal"
    sc = load_scenario(ROOT / "scenarios" / "case_study.yaml")
    Service(sc, fleet=30, journal=journal, token=TOKEN).journal.close()
    assert main(["serve", "robot_failure", "--token", TOKEN, "--journal", str(journal)]) == 2
    assert "written for scenario 'case-study'" in _err(capsys)
    (tmp_path / "not.journal").write_text("hello, not a database")
    assert main(["serve", "--token", TOKEN, "--journal", str(tmp_path / "not.journal")]) == 2
    assert "cannot be opened" in _err(capsys)


def test_a_journal_damaged_inside_is_refused_in_one_line(tmp_path, capsys):
    """A page overwritten in the middle of a journal: refused at start in one line (exit 2)
    by SQLite's integrity check, whichever table the page holds (a damaged page in the table
    the restart reads had ended in a traceback, and one elsewhere had been taken silently)."""
    sc = load_scenario(ROOT / "scenarios" / "case_study.yaml")
    good = tmp_path / "good.journal"
    svc = Service(sc, fleet=30, journal=good, token=TOKEN)
    svc.journal.close()
    data = good.read_bytes()
    pages = len(data) // 4096
    assert pages >= 3
    for page in range(1, pages):
        bad = tmp_path / f"bad{page}.journal"
        bad.write_bytes(data[:page * 4096] + b"\x37" * 4096 + data[(page + 1) * 4096:])
        assert main(["serve", "--token", TOKEN, "--journal", str(bad)]) == 2, page
        assert "damaged" in _err(capsys), page


def test_robots_without_a_service_give_up(capsys, monkeypatch):
    monkeypatch.setattr(clients, "CONNECT_SECONDS", 0.3)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # (closed again: nothing listens there)
    assert main(["robots", f"http://127.0.0.1:{port}", "--token", TOKEN]) == 2
    assert "no service answers at" in _err(capsys)


def test_robots_say_they_wait_and_keep_to_max_seconds(capsys, monkeypatch):
    """While no service answers the clients say so, and --max-seconds bounds the wait."""
    import threading

    monkeypatch.setattr(clients, "CONNECT_SECONDS", 1e6)
    port = _free_port()
    rc: list[int] = []
    t = threading.Thread(target=lambda: rc.append(main(
        ["robots", f"http://127.0.0.1:{port}", "--token", TOKEN, "--max-seconds", "1"])),
        daemon=True)
    t.start()
    t.join(60)  # (a hang fails the test rather than the run)
    assert rc == [2]
    out = capsys.readouterr()
    assert f"no answer from http://127.0.0.1:{port} yet: trying for up to 1 s" in out.out
    assert "no service answers at" in out.err


def test_a_journal_in_use(tmp_path, capsys):
    """A second service on a journal another one holds is refused (two would number their
    orders alike and lose one of each pair); once the first closes it, it opens."""
    from fleet.service.journal import Journal, JournalError

    journal = tmp_path / "j.journal"
    sc = load_scenario(ROOT / "scenarios" / "case_study.yaml")
    first = Service(sc, fleet=30, journal=journal, token=TOKEN)
    with pytest.raises(JournalError, match="in use by another fleet serve"):
        Journal(journal, first.journal.header)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = str(s.getsockname()[1])  # (free once closed)
    assert main(["serve", "--token", TOKEN, "--journal", str(journal), "--port", port]) == 2
    assert "in use by another fleet serve" in _err(capsys)
    first.journal.close()
    Service(sc, fleet=30, journal=journal, token=TOKEN).journal.close()


def test_a_refused_start_writes_no_journal(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        assert main(["serve", "--token", TOKEN, "--port", str(s.getsockname()[1])]) == 2
    assert "cannot listen there" in _err(capsys)
    assert list(tmp_path.iterdir()) == []


def _free_port() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return str(s.getsockname()[1])  # (free once closed)


def test_a_journal_keeps_its_operator_token(tmp_path, capsys, monkeypatch):
    """A restart under another operator token (or none: a new random one) is refused, since
    every registered robot's token derives from it; --new-token replaces it. The journal
    holds no copy of the token."""
    from fleet.service.journal import JournalError, TokenMismatchError

    monkeypatch.delenv("FLEET_TOKEN", raising=False)
    journal = tmp_path / "j.journal"
    other = "another-operator-token-7"
    sc = load_scenario(ROOT / "scenarios" / "case_study.yaml")
    Service(sc, fleet=30, journal=journal, token=TOKEN).journal.close()
    for argv, says in ((["--token", other], "another operator token"),
                       ([], "has an operator token and none was given")):
        assert main(["serve", *argv, "--journal", str(journal), "--port", _free_port()]) == 2
        assert says in _err(capsys)
    Service(sc, fleet=30, journal=journal, token=TOKEN).journal.close()  # the same: taken
    Service(sc, fleet=30, journal=journal, token=other, new_token=True).journal.close()
    with pytest.raises(JournalError, match="another operator token"):
        Service(sc, fleet=30, journal=journal, token=TOKEN)
    with pytest.raises(TokenMismatchError, match="none was given") as refused:
        Service(sc, fleet=30, journal=journal, token=None)  # (a new one is generated)
    assert refused.value.given is False and refused.value.path == journal
    Service(sc, fleet=30, journal=journal, token=other).journal.close()
    fresh = Service(sc, fleet=30, journal=tmp_path / "new.journal", token=None)
    assert fresh.token_generated and len(fresh.token) >= 16 and fresh.token != TOKEN
    fresh.journal.close()
    again = Service(sc, fleet=30, journal=tmp_path / "new.journal", token=fresh.token)
    assert not again.token_generated
    again.journal.close()
    for f in tmp_path.iterdir():
        assert TOKEN.encode() not in f.read_bytes() and other.encode() not in f.read_bytes()
    import sqlite3

    with sqlite3.connect(journal) as db:
        db.execute("update meta set value = '{\"salt\": 7}' where key = 'token'")
    db.close()
    with pytest.raises(JournalError, match="operator token record is damaged"):
        Service(sc, fleet=30, journal=journal, token=other)
    Service(sc, fleet=30, journal=journal, token=other, new_token=True).journal.close()
