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


def test_robots_without_a_service_give_up(capsys, monkeypatch):
    monkeypatch.setattr(clients, "CONNECT_SECONDS", 0.3)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # (closed again: nothing listens there)
    assert main(["robots", f"http://127.0.0.1:{port}", "--token", TOKEN]) == 2
    assert "no service answers at" in _err(capsys)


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
