import json
import math

import numpy as np
import pytest

from gebt.errors import GebtError
from gebt.world import (HELD_OUT_LIMIT, Map, empty_room, load_map, map_from_dict, point_clearance, random_room,
                        save_map, training_seed)


def _obstacles(m: Map):
    """Non-wall segments and circles."""
    return m.segments[~m.is_room_wall()], m.circles


def test_random_room_is_a_pure_function_of_its_seed():
    a, b, c = random_room(7), random_room(7), random_room(8)
    assert a.same_as(b) and a.seed == 7 and a.generator == "random-room"
    assert not a.same_as(c)


@pytest.mark.parametrize("seed", list(range(0, 60)) + [2**32 + 5, 2**63])
def test_random_room_follows_the_spec_rules(seed):
    m = random_room(seed)
    assert (m.width, m.height) == (6.0, 6.0)
    assert m.is_room_wall().sum() == 4
    segs, circles = _obstacles(m)
    per_quadrant = {q: 0 for q in range(4)}
    pieces = [("seg", s) for s in segs] + [("circle", c) for c in circles]
    quadrant_of = []
    for kind, p in pieces:
        if kind == "seg":
            xs, ys = (p[0], p[2]), (p[1], p[3])
            lo_x, hi_x, lo_y, hi_y = min(xs), max(xs), min(ys), max(ys)
            length = math.hypot(p[2] - p[0], p[3] - p[1])
            dx, dy = abs(p[2] - p[0]), abs(p[3] - p[1])
            assert dx < 1e-12 or dy < 1e-12 or abs(dx - dy) < 1e-9  # horizontal, vertical or 45 degrees
            assert 0.5 - 1e-9 <= length <= 1.5 + 1e-9
        else:
            lo_x, hi_x, lo_y, hi_y = p[0] - p[2], p[0] + p[2], p[1] - p[2], p[1] + p[2]
            assert 0.15 <= p[2] <= 0.35
        qx, qy = int(lo_x // 3), int(lo_y // 3)
        q0x, q0y = 3 * qx, 3 * qy
        assert q0x + 0.25 - 1e-9 <= lo_x and hi_x <= q0x + 2.75 + 1e-9
        assert q0y + 0.25 - 1e-9 <= lo_y and hi_y <= q0y + 2.75 + 1e-9
        quadrant_of.append(qy * 2 + qx)
    for q in quadrant_of:
        per_quadrant[q] += 1
    # one obstacle per quadrant: a corner is two segments sharing an end, everything else one piece
    for q, n in per_quadrant.items():
        assert n in (1, 2)
        if n == 2:
            a, b = [p for (kind, p), qq in zip(pieces, quadrant_of) if qq == q]
            assert np.allclose(a[:2], b[:2])
            arms = [math.hypot(s[2] - s[0], s[3] - s[1]) for s in (a, b)]
            assert all(0.5 - 1e-9 <= arm <= 1.2 + 1e-9 for arm in arms)
            assert abs((a[2] - a[0]) * (b[2] - b[0]) + (a[3] - a[1]) * (b[3] - b[1])) < 1e-9  # perpendicular
    assert m.clearance(m.start[0], m.start[1]) >= 0.5
    assert -math.pi <= m.start[2] <= math.pi


def test_all_five_obstacle_types_occur():
    seen = set()
    for seed in range(200):
        m = random_room(seed)
        segs, circles = _obstacles(m)
        if len(circles):
            seen.add("circle")
        for s in segs:
            dx, dy = abs(s[2] - s[0]), abs(s[3] - s[1])
            seen.add("vertical" if dx < 1e-12 else "horizontal" if dy < 1e-12 else "diagonal")
        if len(segs) > len({tuple(np.round(s[:2], 9)) for s in segs}):
            seen.add("corner")
    assert seen == {"circle", "vertical", "horizontal", "diagonal", "corner"}


def test_map_round_trips_through_json(tmp_path):
    m = random_room(3)
    path = save_map(m, tmp_path / "m.json")
    back = load_map(path)
    assert back.same_as(m) and back.seed == 3 and back.generator == "random-room"
    e = load_map(save_map(empty_room(), tmp_path / "e.json"))
    assert e.same_as(empty_room()) and e.seed is None and len(e.circles) == 0


def _write(tmp_path, obj, name="bad.json"):
    p = tmp_path / name
    p.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return p


@pytest.mark.parametrize("mutate, reason", [
    (lambda d: d.pop("segments"), '"segments" is missing'),
    (lambda d: d.update(format="other"), "not a gebt map"),
    (lambda d: d.update(version=9), "version 9"),
    (lambda d: d.update(width="six"), "width must be a finite number"),
    (lambda d: d["segments"].append([1, 2, 3]), "segments[8] must be a list of 4 numbers"),
    (lambda d: d.update(circles=[[1.0, 1.0, -0.2]]), "radius"),
    (lambda d: d.update(start=[1, 2]), "start"),
    (lambda d: d.update(start=[7.0, 2.0, 0.0]), "outside"),
    (lambda d: d.update(start=[3.0, 0.05, 0.0]), "only 0.050 m from an obstacle"),
    (lambda d: d.update(circles=[[2.0, 2.0, 0.3]], start=[2.1, 2.0, 0.0]), "inside an obstacle"),
    (lambda d: d.update(segments=[[1, 1, 1, 1]]), "zero length"),
    (lambda d: d.update(seed=-3), "seed"),
])
def test_malformed_map_files_are_refused_with_the_reason(tmp_path, mutate, reason):
    d = random_room(0).to_dict()
    d["segments"] = d["segments"][:4] + [[1.0, 4.0, 1.5, 4.0]] * 4
    d["circles"] = []
    d["start"] = [3.0, 3.0, 0.0]
    map_from_dict(json.loads(json.dumps(d)))  # the unmutated file is fine
    mutate(d)
    with pytest.raises(GebtError, match=reason.replace("[", r"\[").replace("]", r"\]")) as e:
        load_map(_write(tmp_path, d))
    assert "bad.json" in str(e.value) and "\n" not in str(e.value)


def test_not_json_and_missing_files(tmp_path):
    with pytest.raises(GebtError, match="not valid JSON"):
        load_map(_write(tmp_path, "{ nope"))
    with pytest.raises(GebtError, match="JSON object"):
        load_map(_write(tmp_path, "[1, 2]"))
    with pytest.raises(GebtError, match="no such map file"):
        load_map(tmp_path / "missing.json")


def test_clearance_of_a_point():
    segs = np.array([[0.0, 0.0, 2.0, 0.0]])
    circles = np.array([[5.0, 5.0, 1.0]])
    assert point_clearance(segs, circles, 1.0, 0.5) == pytest.approx(0.5)
    assert point_clearance(segs, circles, -1.0, 0.0) == pytest.approx(1.0)
    assert point_clearance(segs, circles, 5.0, 5.5) == pytest.approx(-0.5)


def test_training_seeds_never_collide_with_held_out_seeds():
    seeds = {training_seed(r, g, i) for r in range(6) for g in range(60) for i in range(3)}
    assert len(seeds) == 6 * 60 * 3
    assert min(seeds) >= HELD_OUT_LIMIT
    assert training_seed(1, 2, 0) == training_seed(1, 2)  # deterministic, index defaults to 0
    assert training_seed(2**32 - 1, 2**20 - 1, 2**11 - 1) < 2**64
    random_room(training_seed(5, 7))  # a usable generator seed
    for bad in [(-1, 0, 0), (0, -1, 0), (0, 0, 2**11), (2**32, 0, 0), (0.5, 0, 0)]:
        with pytest.raises(GebtError):
            training_seed(*bad)
    with pytest.raises(GebtError, match="map seed"):
        random_room(-1)


def test_a_map_whose_size_disagrees_with_its_walls_is_refused(tmp_path):
    import json

    from gebt.world import empty_room, load_map, save_map

    path = save_map(empty_room(), tmp_path / "room.json")
    data = json.loads(path.read_text())
    for width, message in ((1e300, "not the declared"), (5.0, "reach outside")):
        data["width"] = width
        path.write_text(json.dumps(data))
        with pytest.raises(GebtError, match=message):
            load_map(path)
