"""A corpus of bad inputs, each run through the command line (issue 11).

Every case is a few small files in ``tmp_path`` and a command; each must exit 2 with exactly one
line on standard error that names the problem (the field or the file), no traceback, and
quickly: no case may expand an alias bomb, allocate a huge map or run a simulation.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from cli import main
from fleet.inputs import MAX_INPUT_BYTES

GRID = 'layout: {map: "...\\n.#.\\n..."}\n'
"""A 3 x 3 map: top row 1-3 (starts), shelf 5, bottom row 7-9 (goals)."""
TASK = "tasks: [{robot: 1, start: 1, item: 5, goal: 8}]\n"
OK = GRID + TASK


def _bomb(levels: int = 8) -> str:
    """Anchors inside ``description`` that expand to 10**levels strings."""
    rows = ["  - &l0 [xx, xx, xx, xx, xx, xx, xx, xx, xx, xx]"]
    for k in range(1, levels + 1):
        rows.append(f"  - &l{k} [" + ", ".join([f"*l{k - 1}"] * 10) + "]")
    return "description:\n" + "\n".join(rows) + "\n"


def _movingai(header: str, rows: list[str]) -> str:
    return f"type octile\n{header}map\n" + "".join(r + "\n" for r in rows)


MAP = _movingai("height 2\nwidth 3\n", ["...", "..."])
ON_MAP = "layout: {movingai: m.map}\n"
SCEN = "version 1\n0 m.map 3 2 0 0 2 1 3\n0 m.map 3 2 1 0 2 0 3\n"

# (id, files, command after the scenario path, text the one line must hold)
Files = dict[str, str | bytes]
CASES: list[tuple[str, Files, list[str], str]] = [
    # -- bytes that are not UTF-8 text ----------------------------------------------------------
    ("yaml-latin1", {"s.yaml": ("name: caf\xe9\n" + OK).encode("latin-1")}, [],
     "scenario is not UTF-8 text (byte 0xe9 at offset 9)"),
    ("yaml-utf16-bom", {"s.yaml": OK.encode("utf-16")}, [], "scenario is UTF-16 text"),
    ("yaml-utf16-no-bom", {"s.yaml": OK.encode("utf-16-le")}, [], "a NUL byte at offset 1"),
    ("yaml-binary", {"s.yaml": bytes(range(256)) * 4}, [], "scenario is not text"),
    ("map-latin1", {"s.yaml": ON_MAP, "m.map": _movingai("height 1\nwidth 3\n", ["..\xe9"]).encode(
        "latin-1")}, [], "m.map: map file is not UTF-8 text"),
    ("map-utf16", {"s.yaml": ON_MAP, "m.map": MAP.encode("utf-16")}, [],
     "m.map: map file is UTF-16"),
    ("map-binary", {"s.yaml": ON_MAP, "m.map": b"\x89PNG\r\n\x1a\n\0\0"}, [],
     "m.map: map file is not text"),
    ("scen-binary", {"s.yaml": ON_MAP + "batches: [{movingai_scen: {file: x.scen, count: 1}}]\n",
                     "m.map": MAP, "x.scen": b"version 1\n\0\xff\xfe"}, [],
     "x.scen: scenario file is not text"),
    ("scen-utf16", {"s.yaml": ON_MAP + "batches: [{movingai_scen: {file: x.scen, count: 1}}]\n",
                    "m.map": MAP, "x.scen": SCEN.encode("utf-16")}, [],
     "x.scen: scenario file is UTF-16"),
    # -- YAML that would take seconds or gigabytes ---------------------------------------------
    ("bomb-name", {"s.yaml": _bomb() + "name: *l8\n" + OK}, [], "alias bomb"),
    ("bomb-description", {"s.yaml": OK + _bomb()}, [], "alias bomb"),
    ("bomb-layout", {"s.yaml": _bomb() + "layout: *l8\n" + TASK}, [], "alias bomb"),
    ("bomb-robot", {"s.yaml": _bomb() + GRID + "tasks: [{robot: *l8, start: 1, goal: 8}]\n"},
     [], "alias bomb"),
    ("alias-recursive", {"s.yaml": "layout: &x {map: *x}\n"}, [], "recursive document"),
    ("yaml-deep", {"s.yaml": OK + "description: " + "[" * 100 + "]" * 100 + "\n"}, [],
     "nested more than 64 levels"),
    ("yaml-very-deep", {"s.yaml": OK + "description: " + "[" * 5000 + "]" * 5000 + "\n"}, [],
     "malformed YAML: nested too deeply"),
    ("yaml-bad-date", {"s.yaml": "name: 2024-13-45\n" + OK}, [], "month must be in 1..12"),
    ("yaml-huge-int", {"s.yaml": GRID + "tasks: [{robot: " + "9" * 5000 + ", start: 1, goal: 8}]\n"},
     [], "malformed YAML: Exceeds the limit (4300 digits) for integer string conversion"),
    ("yaml-bad-float-tag", {"s.yaml": "name: !!float abc\n" + OK}, [], "malformed YAML"),
    ("name-not-text", {"s.yaml": "name: [a, b]\n" + OK}, [], "name: expected text, got list"),
    ("name-too-long", {"s.yaml": f"name: {'n' * 500}\n" + OK}, [], "name: at most 100 characters"),
    ("description-mapping", {"s.yaml": "description: {a: 1}\n" + OK}, [], "description: expected text"),
    # -- MovingAI headers checked before anything is allocated ---------------------------------
    ("map-width-huge", {"s.yaml": ON_MAP, "m.map": _movingai("height 2\nwidth 1000000000000\n",
                                                               ["...", "..."])}, [], "width '1000000000000': a map has 1 to 4,194,304 cells"),
    ("map-width-negative", {"s.yaml": ON_MAP, "m.map": _movingai("height 2\nwidth -4\n", ["..."])},
     [], "positive integer width, got '-4'"),
    ("map-height-huge", {"s.yaml": ON_MAP, "m.map": _movingai("height 99999999\nwidth 99999\n",
                                                                ["..."])}, [], "height '99999999', width '99999'"),
    ("map-height-zero", {"s.yaml": ON_MAP, "m.map": _movingai("height 0\nwidth 3\n", [])}, [],
     "height '0', width '3': a map has 1 to"),
    ("map-height-text", {"s.yaml": ON_MAP, "m.map": _movingai("height two\nwidth 3\n", ["..."])},
     [], "positive integer height, got 'two'"),
    ("map-no-width", {"s.yaml": ON_MAP, "m.map": _movingai("height 1\n", ["..."])}, [],
     "positive integer width, got ''"),
    ("map-only-walls", {"s.yaml": ON_MAP, "m.map": _movingai("height 1\nwidth 3\n", ["@@T"])},
     [], "layout: the map has no free (aisle) cell"),
    ("ascii-only-walls", {"s.yaml": 'layout: {map: "@@@\\n@@@"}\n'}, [],
     "layout: the map has no free (aisle) cell"),
]


def _bad_files(tmp_path: Path, files: Files) -> Path:
    for name, body in files.items():
        p = tmp_path / name
        if isinstance(body, bytes):
            p.write_bytes(body)
        else:
            p.write_text(body, encoding="utf-8")
    return tmp_path / "s.yaml"


def _one_line(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and err.endswith("\n"), err[:2000]
    assert "Traceback" not in err and len(err) < 400, err[:2000]
    return err


@pytest.mark.parametrize(("files", "args", "message"), [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, files, args, message):
    path = _bad_files(tmp_path, files)
    err = _one_line(capsys, ["supervise", str(path), *args])
    assert err.startswith(f"fleet: error: {path}") and message in err, err


def test_oversized_file_is_refused_unread(tmp_path, capsys):
    p = tmp_path / "s.yaml"
    with p.open("wb") as f:
        f.truncate(MAX_INPUT_BYTES + 1)  # sparse: no 16 MiB written
    assert "scenario is larger than 16 MiB" in _one_line(capsys, ["supervise", str(p)])


def test_small_anchors_still_work(tmp_path, capsys):
    """Aliases are limited, not banned: sharing a task's fields is fine."""
    p = tmp_path / "s.yaml"
    p.write_text(GRID + "tasks:\n  - &t {robot: 1, start: 1, item: 5, goal: 8}\n"
                 "  - {<<: *t, robot: 2, start: 3}\n")
    assert main(["supervise", str(p)]) == 0
