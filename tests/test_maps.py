"""Map loading and validation: the shipped maps, and every error a bad file gets."""

import hashlib

import numpy as np
import pytest

from tests.helpers import map_text
from tests.reference.bfs import distance_field
from warehouse_marl.core import DOCK, SHELF, MapError, load_map, parse_map
from warehouse_marl.core.routing import RouteTable
from warehouse_marl.core.scenarios import custom_scenario, get_scenario, maps_dir
from warehouse_marl.policies import make_policy

HEADER = "name: t\nsource: test\nnotes: none\n\n"


def grid(*rows: str) -> str:
    """A map file's text (not parsed: the error tests load it from a file)."""
    return map_text(*rows, notes="none")


def test_shipped_maps_match_the_scenarios():
    for name, expected_shape in (("S1A2", (110, 110)), ("S2A3", (110, 110))):
        scenario = get_scenario(name)
        path = maps_dir() / scenario.map_path
        wmap = scenario.load_map()
        assert wmap.shape == expected_shape
        assert wmap.sha256 == hashlib.sha256(path.read_bytes()).hexdigest() == scenario.map_sha256
        assert len(wmap.shelf_cells) > 50 and len(wmap.dock_cells) >= 4
        # The paper's S2 is regular with 2 dock areas; S1 has 1 (docks within a few ft of each other).
    s1, s2 = get_scenario("S1A2").load_map(), get_scenario("S2A4").load_map()
    assert np.ptp(s1.cols[s1.dock_cells]) <= 5
    assert np.ptp(s2.cols[s2.dock_cells]) > 20


def test_parse_small_map():
    wmap = parse_map(grid("#####", "#S.D#", "#####"))
    assert wmap.shape == (3, 5)
    assert wmap.kinds[1, 1] == SHELF and wmap.kinds[1, 3] == DOCK
    assert wmap.shelf_cells.tolist() == [6] and wmap.dock_cells.tolist() == [8]
    assert wmap.start_cells.tolist() == [7]
    assert wmap.rc([6, 8]).tolist() == [[1, 1], [1, 3]]
    assert parse_map(wmap.to_text()).kinds.tolist() == wmap.kinds.tolist()


@pytest.mark.parametrize(
    "text, message",
    [
        (grid("#####", "#S.x#", "#####"), "t.txt:1:3: unknown glyph 'x'"),
        (grid("#####", "#S.D", "#####"), "t.txt:1:4: ragged row"),
        (grid("#####", "#..D#", "#####"), "t.txt:0:0: no shelf ('S') location"),
        (grid("#####", "#S..#", "#####"), "t.txt:0:0: no dock ('D') location"),
        (grid("#######", "#S.D#S#", "#######"), "t.txt:1:5: shelf location not reachable from the one at (1, 1)"),
        (grid("#######", "#S.#.D#", "#######"), "t.txt:1:5: dock location not reachable"),
        ("name: t\nsource: s\n\n###\n#S#\n", "t.txt:0:0: header lacks 'notes:'"),
        ("name: t\nsource: s\nnotes: n\nbad header line\n\n#\n", "t.txt:0:0: header line 4"),
        (HEADER, "t.txt:0:0: no grid"),
    ],
)
def test_bad_maps_name_file_row_col(tmp_path, text, message):
    path = tmp_path / "t.txt"
    path.write_text(text)
    with pytest.raises(MapError) as info:
        load_map(path)
    assert str(info.value).startswith(message.replace("t.txt", str(path)))


def test_unreadable_and_non_utf8(tmp_path):
    with pytest.raises(MapError, match="cannot read map file"):
        load_map(tmp_path / "missing.txt")
    path = tmp_path / "bin.txt"
    path.write_bytes(b"\xff\xfe")
    with pytest.raises(MapError, match="not UTF-8"):
        load_map(path)


def test_one_row_map_parses_and_runs(tmp_path):
    """A single row is a valid grid (it used to be refused as "no grid")."""
    wmap = parse_map(grid("S..D"))
    assert wmap.shape == (1, 4) and wmap.start_cells.tolist() == [1, 2]
    assert wmap.neighbours[0].tolist() == [-1, -1, -1, 1]
    path = tmp_path / "row.txt"
    path.write_text(grid("S..D.S"))
    metrics = custom_scenario(path, num_amrs=2, num_tasks=4).run(make_policy("std"), seed=1)
    assert metrics.delivered == 4 and not metrics.truncated


def test_pockets_are_not_start_cells():
    wmap = parse_map(grid("#######", "#S.D#.#", "#######"))
    assert wmap.start_cells.tolist() == [wmap.cell(1, 2)]


def test_distance_fields_match_plain_bfs_on_s1():
    wmap = get_scenario("S1A2").load_map()
    table = RouteTable(wmap)
    rng = np.random.default_rng(0)
    for goal in rng.choice(np.concatenate([wmap.shelf_cells, wmap.dock_cells]), size=5, replace=False):
        expected = distance_field(wmap, int(goal))
        np.testing.assert_array_equal(table.field(int(goal)), expected)
        src = int(rng.choice(wmap.start_cells))
        route = table.route(src, int(goal))
        assert len(route) == expected[src] and route[-1] == goal
        steps = [src, *route]
        assert all(b in wmap.neighbours[a] for a, b in zip(steps, steps[1:]))
        assert all(wmap.passable[c] for c in route)
