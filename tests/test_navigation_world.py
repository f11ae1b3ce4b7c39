"""The navigation task's nine-room arenas (SPEC 11): the generator's invariants, read from the walls
themselves; determinism; map files with a task and rooms; bad input; `gebt map --task navigation`."""

import json
import math
from collections import Counter

import numpy as np
import pytest

from gebt.errors import GebtError
from gebt.tasks import MAP_GENERATORS, TASKS, make_map
from gebt.tasks import navigation as N
from gebt.world import load_map, map_from_dict, random_room, save_map, training_seed
from helpers import run

SEEDS = list(range(150)) + [2**32, training_seed(3, 9), 2**63]


def covered(m, a, b, s):
    """Whether the point at coordinate s along the wall line between rooms a and b lies on a wall segment."""
    g = m.rooms
    row, col = divmod(a, 3)
    east = b == a + 1
    px, py = (g.x_edges[col + 1], s) if east else (s, g.y_edges[row + 1])
    for x0, y0, x1, y1 in m.segments:
        if east and x0 == x1 == px and min(y0, y1) <= py <= max(y0, y1):
            return True
        if not east and y0 == y1 == py and min(x0, x1) <= px <= max(x0, x1):
            return True
    return False


def openings(m, a, b, step=0.005):
    """The open intervals of the wall piece between rooms a and b, found by walking along it."""
    g = m.rooms
    row, col = divmod(a, 3)
    lo, hi = (g.y_edges[row], g.y_edges[row + 1]) if b == a + 1 else (g.x_edges[col], g.x_edges[col + 1])
    gaps, start = [], None
    for s in np.arange(lo + step / 2, hi, step):
        if not covered(m, a, b, s):
            start = s if start is None else start
        elif start is not None:
            gaps.append((start, s))
            start = None
    if start is not None:
        gaps.append((start, hi))
    return lo, hi, gaps


@pytest.mark.parametrize("seed", SEEDS[::5] + SEEDS[-3:])
def test_the_walls_have_exactly_the_recorded_doorways_and_every_room_is_reachable(seed):
    m = N.nine_rooms(seed)
    g = m.rooms
    doors = {(int(a), int(b)): row for a, b, *row in g.doorways.tolist()}
    links = {r: set() for r in range(9)}
    for a, b in N.pieces():
        lo, hi, gaps = openings(m, a, b)
        if (a, b) not in doors:
            assert gaps == []
            continue
        assert len(gaps) == 1  # one doorway: the piece is two segments with one gap between
        x0, y0, x1, y1 = doors[(a, b)]
        g0, g1 = (y0, y1) if b == a + 1 else (x0, x1)
        assert gaps[0][0] == pytest.approx(g0, abs=0.006) and gaps[0][1] == pytest.approx(g1, abs=0.006)
        links[a].add(b)
        links[b].add(a)
    seen, todo = {0}, [0]  # reachability over the openings read from the walls, not the generator's record
    while todo:
        for nxt in links[todo.pop()] - seen:
            seen.add(nxt)
            todo.append(nxt)
    assert seen == set(range(9)) == N.reachable_rooms(g)


@pytest.mark.parametrize("seed", SEEDS)
def test_sizes_doorways_and_start_follow_the_spec(seed):
    m = N.nine_rooms(seed)
    g = m.rooms
    assert (m.width, m.height, m.task, m.generator, m.seed) == (18.0, 18.0, "navigation", "nine-rooms", seed)
    for edges in (g.x_edges, g.y_edges):
        assert edges[0] == 0.0 and edges[-1] == 18.0
        sizes = np.diff(edges)
        assert np.all((sizes >= 4.0) & (sizes <= 8.0)) and sizes.sum() == pytest.approx(18.0)
    assert 8 <= len(g.doorways) <= 12  # the tree's 8, and up to 4 more
    # 4 outer walls, each interior piece one segment, two with a doorway
    assert len(m.segments) == 4 + 12 + len(g.doorways) and len(m.circles) == 0
    for a, b, x0, y0, x1, y1 in g.doorways.tolist():
        ra, rb = g.bounds(int(a)), g.bounds(int(b))
        width = math.hypot(x1 - x0, y1 - y0)
        assert 0.8 <= width <= 1.5
        if b == a + 1:
            assert x0 == x1 == ra[2]
            lo, hi, s0, s1 = ra[1], ra[3], y0, y1
        else:
            assert y0 == y1 == ra[3] and b == a + 3
            lo, hi, s0, s1 = ra[0], ra[2], x0, x1
        assert s0 - lo >= 0.3 - 1e-12 and hi - s1 >= 0.3 - 1e-12
        assert rb[0] <= (x0 + x1) / 2 <= rb[2] and rb[1] <= (y0 + y1) / 2 <= rb[3]
    x, y, psi = m.start
    assert g.room_of(x, y) == 0 and -math.pi < psi <= math.pi and m.start_placement == "wall"
    assert 0.3 <= m.clearance(x, y) <= 0.5  # on the wall-following band (the default placement)
    assert N.beacon(m) == (x, y)
    o = N.nine_rooms(seed, "open")
    x, y, psi = o.start
    assert g.room_of(x, y) == 0 and o.clearance(x, y) >= 0.5 and -math.pi <= psi <= math.pi
    assert o.start_placement == "open" and N.beacon(o) == (x, y)


# -- start placement (issue 23) -----------------------------------------------------------------------------

def _point_segment(px, py, x0, y0, x1, y1):
    ex, ey = x1 - x0, y1 - y0
    s = min(1.0, max(0.0, ((px - x0) * ex + (py - y0) * ey) / (ex * ex + ey * ey)))
    return math.hypot(px - x0 - s * ex, py - y0 - s * ey)


@pytest.mark.parametrize("chunk", range(4))
def test_a_wall_start_is_on_the_wall_following_band_away_from_corners_and_doorways(chunk):
    """The invariants, read from the walls, the doorways and a ray cast, not from the generator's helpers:
    0.3-0.5 m from one wall of room 0, >= 0.5 m from every other wall, every corner of room 0, every doorway
    post and every doorway's opening; heading along that wall with it on the left."""
    from gebt.sim.reference import ray

    seeds = list(range(chunk * 150, chunk * 150 + 150)) + [training_seed(chunk, g) for g in range(25)]
    for seed in seeds:
        m = N.nine_rooms(seed)
        g = m.rooms
        x, y, psi = m.start
        assert g.room_of(x, y) == 0, seed
        x_lo, y_lo, x_hi, y_hi = g.bounds(0)
        assert x_lo < x < x_hi and y_lo < y < y_hi
        d = sorted((_point_segment(x, y, *row), i) for i, row in enumerate(m.segments.tolist()))
        near, i = d[0]
        assert 0.3 <= near <= 0.5 and d[1][0] >= 0.5, seed
        corners = [(cx, cy) for cx in (x_lo, x_hi) for cy in (y_lo, y_hi)]
        posts = [p for row in g.doorways.tolist() for p in ((row[2], row[3]), (row[4], row[5]))]
        assert min(math.hypot(x - px, y - py) for px, py in corners + posts) >= 0.5, seed
        for row in g.doorways.tolist():  # the opening itself, as if closed
            assert _point_segment(x, y, *row[2:]) >= 0.5, seed
        x0, y0, x1, y1 = m.segments[i]
        c, s = math.cos(psi), math.sin(psi)
        assert abs(c * (y1 - y0) - s * (x1 - x0)) < 1e-9 * math.hypot(x1 - x0, y1 - y0)  # along the wall
        assert ray(m, x, y, -s, c) == pytest.approx(near, abs=1e-9)  # the left ray meets it: the wall on the left
        assert ray(m, x, y, s, -c) > 0.5 + 1e-9 and ray(m, x, y, c, s) >= 0.5  # right and ahead: clear


def test_wall_starts_use_every_wall_of_the_start_room_and_its_whole_band():
    walls, distances = Counter(), []
    for seed in range(400):
        m = N.nine_rooms(seed)
        x, y, psi = m.start
        x_lo, y_lo, x_hi, y_hi = m.rooms.bounds(0)
        side = min((x - x_lo, "west"), (y - y_lo, "south"), (x_hi - x, "east"), (y_hi - y, "north"))
        walls[side[1]] += 1
        distances.append(side[0])
        # the heading with that wall on the left: west wall -> north, south -> west, east -> south, north -> east
        want = {"west": math.pi / 2, "south": math.pi, "east": -math.pi / 2, "north": 0.0}[side[1]]
        assert psi == want, seed
    assert set(walls) == {"west", "south", "east", "north"} and min(walls.values()) > 50, walls
    assert 0.3 <= min(distances) < 0.32 and 0.48 < max(distances) <= 0.5


def test_the_walls_of_a_seed_do_not_depend_on_the_start_placement():
    for seed in (0, 5, 2**32 + 1):
        a, b = N.nine_rooms(seed, "wall"), N.nine_rooms(seed, "open")
        assert np.array_equal(a.segments, b.segments) and a.rooms.same_as(b.rooms) and a.start != b.start


def test_the_open_start_is_the_first_readings_bit_for_bit():
    # start poses of gebt before start placements (main cb11968), for held-out and training seeds
    old = {0: (2.2125909194840694, 2.5167563868749196, 2.452166074285545),
           1: (4.956517592586585, 3.1271571269963343, 1.8038832849133222),
           7: (0.6498697465231035, 2.8143078073669328, 0.04883440092628666),
           2**32 + 5: (4.1190445743661055, 3.054872814115954, -2.0435080529601377)}
    for seed, start in old.items():
        assert N.nine_rooms(seed, "open").start == start
        assert make_map("navigation", seed, "open").start == start == TASKS["navigation"].map(seed, "open").start


def test_the_start_placement_is_checked_and_wall_following_has_one():
    assert TASKS["navigation"].starts == ("wall", "open") and TASKS["wall-following"].starts == ("open",)
    assert make_map("navigation", 3).same_as(N.nine_rooms(3, "wall"))
    assert make_map("wall-following", 3, "open").same_as(random_room(3))
    with pytest.raises(GebtError, match="start placement must be one of wall, open, not 'floor'"):
        make_map("navigation", 3, "floor")
    with pytest.raises(GebtError, match="start placement must be one of"):
        N.nine_rooms(3, "floor")
    with pytest.raises(GebtError, match="wall-following task has one start placement, open"):
        make_map("wall-following", 3, "wall")


def test_extra_doorways_come_with_probability_0_4():
    extra = [len(N.nine_rooms(s).rooms.doorways) - 8 for s in range(400)]
    share = sum(extra) / (4 * len(extra))  # 4 pieces off the tree each map
    assert abs(share - 0.4) < 4 * math.sqrt(0.4 * 0.6 / (4 * len(extra)))
    assert set(extra) == {0, 1, 2, 3, 4}


def test_the_spanning_tree_is_uniform_over_the_192_trees_of_the_grid():
    rng = np.random.default_rng(1)
    counts = Counter(frozenset(N.spanning_tree(rng)) for _ in range(9600))
    assert len(counts) == 192  # the 3 x 3 grid graph has 192 spanning trees
    for tree in counts:
        assert len(tree) == 8
    # 50 expected each; a binomial's 6 sigma is 42
    assert min(counts.values()) > 50 - 42 and max(counts.values()) < 50 + 42


def test_the_arena_is_a_pure_function_of_its_seed():
    a, b, c = N.nine_rooms(11), N.nine_rooms(11), N.nine_rooms(12)
    assert a.same_as(b) and not a.same_as(c)
    assert make_map("navigation", 11).same_as(a) and make_map("wall-following", 11).same_as(random_room(11))
    with pytest.raises(GebtError, match="map seed"):
        N.nine_rooms(-1)
    with pytest.raises(GebtError, match="unknown task 'nowhere'"):
        make_map("nowhere", 1)


def test_both_tasks_are_runnable_map_tasks():
    assert set(MAP_GENERATORS) == set(TASKS) == {"wall-following", "navigation"}
    assert TASKS["navigation"].sensors.names == ("front", "left", "right", "d_left", "d_right", "rssi_direction",
                                                "wall_direction")


def test_map_files_record_the_task_and_rooms(tmp_path):
    m = N.nine_rooms(4)
    back = load_map(save_map(m, tmp_path / "n.json"))
    assert back.same_as(m) and back.task == "navigation" and back.rooms.same_as(m.rooms)
    assert back.seed == 4 and back.generator == "nine-rooms" and back.start_placement == "wall"
    assert json.loads((tmp_path / "n.json").read_text())["start_placement"] == "wall"
    o = load_map(save_map(N.nine_rooms(4, "open"), tmp_path / "o.json"))
    assert o.start_placement == "open" and o.same_as(N.nine_rooms(4, "open"))
    w = load_map(save_map(random_room(4), tmp_path / "w.json"))
    assert w.task == "wall-following" and w.rooms is None and w.start_placement is None
    assert "start_placement" not in json.loads((tmp_path / "w.json").read_text())  # wall-following files as before
    old = random_room(4).to_dict()
    del old["task"]  # a file from before tasks
    assert map_from_dict(old).task == "wall-following"
    # the same walls without the rooms are a different map
    d = m.to_dict()
    del d["rooms"]
    assert not map_from_dict(d).same_as(m)


def test_a_navigation_map_file_from_before_start_placements_reads_as_open_and_flies_as_before(tmp_path):
    from gebt.sim.simulation import fly

    d = N.nine_rooms(4, "open").to_dict()
    del d["start_placement"]  # as gebt wrote it before issue 23
    p = tmp_path / "old.json"
    p.write_text(json.dumps(d))
    m = load_map(p)
    assert m.start_placement == "open" and m.start == N.nine_rooms(4, "open").start
    a = fly("baseline", m, task="navigation", duration=20.0)
    b = fly("baseline", 4, task="navigation", duration=20.0, start="open")
    assert np.array_equal(a.trajectory, b.trajectory) and a.metrics == b.metrics
    assert a.settings["start"] == "open"
    for bad, reason in (("floor", 'must be one of "wall", "open", not "floor"'), (3, "not 3")):
        p.write_text(json.dumps({**d, "start_placement": bad}))
        with pytest.raises(GebtError, match=reason):
            load_map(p)
    w = random_room(1).to_dict()
    p.write_text(json.dumps({**w, "start_placement": "open"}))
    with pytest.raises(GebtError, match="not the wall-following task"):
        load_map(p)


def _door(d, column, value):
    d["rooms"]["doorways"][0][column] = value


def _bad(mutate):
    d = json.loads(json.dumps(N.nine_rooms(2).to_dict()))
    mutate(d)
    return d


@pytest.mark.parametrize("mutate, reason", [
    (lambda d: d.update(task="navigaton"), 'unknown task "navigaton"'),
    (lambda d: d.update(task=3), "unknown task 3"),
    (lambda d: d.update(rooms=[1, 2]), '"rooms" must be an object'),
    (lambda d: d["rooms"].pop("doorways"), '"rooms" must be an object'),
    (lambda d: d["rooms"].update(x_edges="wide"), "rooms.x_edges must be a list"),
    (lambda d: d["rooms"].update(x_edges=[0, 6, 12, 17]), "x_edges must run from 0"),
    (lambda d: d["rooms"].update(y_edges=[0, 12, 6, 18]), "y_edges must increase"),
    (lambda d: d["rooms"]["doorways"].append([0, 1, 2]), r"rooms.doorways\[\d+\] must be a list of 6"),
    (lambda d: _door(d, 0, 0.5), "must be integers"),
    (lambda d: _door(d, 2, "x"), "must be a finite number"),
    (lambda d: _door(d, 1, 4), "rooms 0 and 4 are not adjacent"),
    (lambda d: _door(d, 1, 9), "not two rooms 0..8"),
    (lambda d: _door(d, 2, 1.0), "not on the wall"),
    (lambda d: d["segments"].append(d["rooms"]["doorways"][0][2:]), "a wall closes the gap"),
])
def test_malformed_rooms_are_refused_with_the_reason(tmp_path, mutate, reason):
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(_bad(mutate)))
    with pytest.raises(GebtError, match=reason) as e:
        load_map(p)
    assert "bad.json" in str(e.value) and "\n" not in str(e.value)


def test_gebt_map_task_navigation_describes_draws_and_saves(tmp_path):
    r = run("map", "--task", "navigation", "--seed", 6)
    m = N.nine_rooms(6)
    assert r.exit_code == 0, r.output
    assert r.output.splitlines() == N.describe(m)
    assert "nine-rooms seed 6 (navigation)" in r.output and "beacon x=" in r.output
    assert r.output.count("doorway rooms") == len(m.rooms.doorways)
    r = run("map", "--task", "navigation", "--seed", 6, "-o", tmp_path / "n.json")
    assert r.exit_code == 0 and load_map(tmp_path / "n.json").same_as(m)
    r = run("map", "--task", "navigation", "--seed", 6, "-o", tmp_path / "n.png")
    assert r.exit_code == 0 and (tmp_path / "n.png").read_bytes()[:4] == b"\x89PNG"
    r = run("map", "--task", "navigation", "--seed", 6, "--start", "open", "-o", tmp_path / "o.json")
    assert r.exit_code == 0 and load_map(tmp_path / "o.json").same_as(N.nine_rooms(6, "open"))
    r = run("map", "--task", "navigation", "--seed", 6, "--start", "open")
    assert r.exit_code == 0 and r.output.splitlines() == N.describe(N.nine_rooms(6, "open"))
    assert "(room 0, open start)" in r.output
    r = run("map", "--seed", 6, "--start", "wall")
    assert r.exit_code == 2 and "error: the wall-following task has one start placement, open" in r.output
    r = run("map", "--task", "navigation", "--empty")
    assert r.exit_code == 2 and "error: --empty is the wall-following task's empty room" in r.output
    r = run("map", "--task", "maze")
    assert r.exit_code == 2 and "error:" in r.output and "'wall-following', 'navigation'" in r.output
