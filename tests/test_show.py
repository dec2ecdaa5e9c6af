"""fleet show: the numbered map of a scenario, checked against the numbering rule."""

from __future__ import annotations

from cli import main


def test_fleet_show_prints_the_numbered_map_and_writes_a_png(tmp_path, capsys):
    from fleet.config.io import SCENARIO_DIR, load_scenario
    from fleet.models.tasks import pickable_items

    png = tmp_path / "map.png"
    assert main(["show", "--png", str(png)]) == 0
    out = capsys.readouterr().out.splitlines()
    lay = load_scenario(SCENARIO_DIR / "case_study.yaml").layout
    items = set(pickable_items(lay))
    rows = out[1:1 + lay.rows]
    # Every cell's number where the rule puts it: row (c - 1) // cols, column (c - 1) % cols.
    for r, line in enumerate(rows):
        cells = line.split()
        assert len(cells) == lay.cols
        for k, text in enumerate(cells):
            c = r * lay.cols + k + 1
            assert text.strip("[]()SGB") == str(c)
            assert text[0] in "[(" if lay.is_shelf(c) else text[0].isdigit()
            assert (text[0] == "[") == (c in items)
            assert text.endswith("S") == lay.is_start(c) and text.endswith("G") == lay.is_goal(c)
    assert any("robot 1: 7 -> 32 -> 70" in line for line in out)
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert main(["show", "large_warehouse", "--no-png"]) == 0
    assert "cells 1-10143" in capsys.readouterr().out
