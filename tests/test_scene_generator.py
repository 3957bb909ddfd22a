"""The procedural garage engine: determinism, validity, level ranges, validation, arguments."""

from __future__ import annotations

import copy
import re

import numpy as np
import pytest
import shapely

from multipark.bev.config import BEVConfig
from multipark.io import InputError, read_scenes, write_scenes
from multipark.scenes.generator import TARGETS_PER_LOT, generate_scenes, lot_scenes
from multipark.scenes.levels import LEVELS, get_level
from multipark.scenes.lot import build_lot
from multipark.scenes.validate import scene_problems
from multipark.vehicle import DEFAULT_VEHICLE, Vehicle

DIFFICULTIES = ("normal", "complex", "extreme")
TYPES = ("perpendicular", "parallel", "angled", "mixed")
V = DEFAULT_VEHICLE


@pytest.fixture(scope="module")
def scenes_by_case():
    """A few scenes of every difficulty × requested slot type."""
    return {(d, t): generate_scenes(d, t, 4, 11) for d in DIFFICULTIES for t in TYPES}


def _all(scenes_by_case):
    return [s for ss in scenes_by_case.values() for s in ss]


def _dicts(scenes):
    return [s.to_dict() for s in scenes]


# --- determinism ---------------------------------------------------------------------------

def test_same_arguments_same_scenes_and_prefix_stable():
    long = generate_scenes("complex", "mixed", 8, 5)
    assert _dicts(long) == _dicts(generate_scenes("complex", "mixed", 8, 5))
    for k in (1, 2, 4):
        assert _dicts(generate_scenes("complex", "mixed", k, 5)) == _dicts(long[:k])
    assert _dicts(lot_scenes("complex", "mixed", 5, 1)) == _dicts(long[TARGETS_PER_LOT:2 * TARGETS_PER_LOT])


def test_seed_and_level_change_the_scenes():
    a = generate_scenes("normal", "perpendicular", 2, 1)
    b = generate_scenes("normal", "perpendicular", 2, 2)
    c = generate_scenes("extreme", "perpendicular", 2, 1)
    assert not np.allclose(a[0].start, b[0].start)
    assert not np.allclose(a[0].start, c[0].start)


def test_one_lot_serves_several_targets():
    s = generate_scenes("normal", "angled", TARGETS_PER_LOT, 3)
    assert len({tuple(np.round(x.target.corners.ravel(), 6)) for x in s}) == TARGETS_PER_LOT
    assert all(np.array_equal(x.bounds, s[0].bounds) for x in s)
    assert all(len(x.obstacles) == len(s[0].obstacles) for x in s)


# --- validity, ids, round trip --------------------------------------------------------------

def test_every_scene_is_valid_and_well_named(scenes_by_case):
    for (d, t), scenes in scenes_by_case.items():
        for i, s in enumerate(scenes):
            assert scene_problems(s) == [], s.id
            assert s.difficulty == d
            assert s.slot_type == t if t != "mixed" else s.slot_type in ("perpendicular", "parallel", "angled")
            assert s.id == f"{d}-{s.slot_type}-0011-{'mixed-' if t == 'mixed' else ''}{i:06d}"
            free = [x for x in s.slots if not x.occupied and np.allclose(x.corners, s.target.corners)]
            assert len(free) == 1  # the target is one of the listed slots, and free
            kinds = {o.kind for o in s.obstacles}
            assert kinds <= {"car", "pillar", "wall", "curb", "box"}
            if d == "normal":
                assert kinds <= {"car", "box"}
            else:
                assert {"pillar", "wall"} <= kinds


def test_round_trip_through_scene_files(scenes_by_case, tmp_path):
    scenes = _all(scenes_by_case)
    unique = list({s.id: s for s in scenes}.values())
    assert len(unique) == len(scenes)  # ids never collide, "mixed" runs included
    path = tmp_path / "scenes.json"
    write_scenes(path, unique)
    back = read_scenes(path)
    assert _dicts(back) == _dicts(unique)
    assert all(scene_problems(s) == [] for s in back)


def test_other_vehicle_is_recorded_and_fits():
    small = Vehicle(wheelbase=2.5, front_overhang=0.8, rear_overhang=0.7, width=1.7)
    s = generate_scenes("extreme", "perpendicular", 2, 0, vehicle=small)
    assert all(x.vehicle == small and "vehicle" in x.to_dict() for x in s)
    assert all(scene_problems(x) == [] for x in s)
    width = _bay_width(s[0].target.corners)
    lo, hi = LEVELS["extreme"].slot_width_range(small.width)
    assert lo - 1e-9 <= width <= hi + 1e-9


# --- geometry of the levels -----------------------------------------------------------------

def _bay_width(corners: np.ndarray) -> float:
    """Width across a parallelogram slot: area / length of its side along the slot axis."""
    return shapely.Polygon(corners).area / np.linalg.norm(corners[3] - corners[0])


def test_level_table_holds_hopes_numbers():
    assert [LEVELS[d].slot_width_margin for d in DIFFICULTIES] == [(0.85, 1.20), (0.40, 0.85), (0.25, 0.40)]
    lengths = [LEVELS[d].parallel_length_range(V.length) for d in DIFFICULTIES]
    assert np.allclose(lengths, [(1.25 * V.length, 1.25 * V.length + 0.5), (V.length + 0.9, 1.25 * V.length),
                                 (V.length + 0.6, V.length + 0.9)])
    assert [LEVELS[d].aisle_width_bay for d in DIFFICULTIES] == [7.0, 6.0, 5.0]
    assert [LEVELS[d].aisle_width_parallel for d in DIFFICULTIES] == [4.5, 4.0, 3.5]
    assert [LEVELS[d].max_across_aisle for d in DIFFICULTIES] == [3, 5, 8]
    assert [LEVELS[d].structures for d in DIFFICULTIES] == [False, True, True]


def test_target_slot_sizes_fall_in_level_ranges(scenes_by_case):
    for (d, _), scenes in scenes_by_case.items():
        level = LEVELS[d]
        for s in scenes:
            c = s.target.corners
            if s.slot_type == "parallel":
                size, (lo, hi) = np.linalg.norm(c[2] - c[3]), level.parallel_length_range(V.length)
            else:
                size, (lo, hi) = _bay_width(c), level.slot_width_range(V.width)
            assert lo - 1e-4 <= size <= hi + 1e-4, (s.id, size, lo, hi)


@pytest.mark.parametrize("difficulty", DIFFICULTIES)
@pytest.mark.parametrize("slot_type", ("perpendicular", "parallel", "angled"))
def test_lot_aisle_and_obstacles_across_it(difficulty, slot_type):
    level = get_level(difficulty)
    for k in range(3):
        lot = build_lot(np.random.default_rng([7, k]), level, slot_type, V, TARGETS_PER_LOT)
        n = lot.n_target_row
        near, far = lot.slots[:n], lot.slots[n:]
        assert np.allclose(near[:, 2:, 1], 0.0) and np.allclose(far[:, 2:, 1], lot.aisle_width)
        assert lot.aisle_width == pytest.approx(level.aisle_width(slot_type))
        assert lot.aisle_width == {"normal": (7.0, 4.5), "complex": (6.0, 4.0),
                                   "extreme": (5.0, 3.5)}[difficulty][slot_type == "parallel"]
        across = int(lot.occupied[n:].sum())
        assert min(level.min_across_aisle, len(far)) <= across <= level.max_across_aisle
        assert not lot.occupied[lot.targets].any() and np.all(lot.targets < n)
        if slot_type == "angled":
            assert lot.axis_deg in (45.0, 60.0, 120.0, 135.0)
        slots = shapely.polygons(lot.slots)
        obstacles = shapely.polygons(lot.obstacles)
        # parked cars and boxes sit inside their slots; nothing touches a free slot
        free = slots[~lot.occupied]
        assert not shapely.intersects(obstacles[:, None], free[None, :]).any()
        if level.structures:
            kinds = np.array(lot.obstacle_kinds)
            pillars = obstacles[kinds == "pillar"]
            assert len(pillars) > 0 and not shapely.intersects(pillars[:, None], slots[None, :]).any()


def test_target_pose_is_centred_and_faces_the_aisle(scenes_by_case):
    for s in _all(scenes_by_case):
        c = s.target.corners
        fp = V.footprint(s.target.pose)
        assert np.allclose(fp.mean(axis=0), c.mean(axis=0), atol=1e-4)
        heading = np.array([np.cos(s.target.pose[2]), np.sin(s.target.pose[2])])
        entrance = c[3] - c[2]
        if s.slot_type == "parallel":
            assert abs(np.dot(heading, entrance)) == pytest.approx(np.linalg.norm(entrance), rel=1e-6)
        else:  # reverse-in: the nose points from the slot to its entrance
            assert np.dot(0.5 * (c[2] + c[3]) - c.mean(axis=0), heading) > 0


def test_start_is_in_the_aisle_near_the_target_and_clear(scenes_by_case):
    for s in _all(scenes_by_case):
        c = s.target.corners
        along = c[2] - c[3]
        along /= np.linalg.norm(along)
        centre = V.footprint(s.start).mean(axis=0)
        reach = 9.0 if s.slot_type == "parallel" else 7.5
        assert abs(np.dot(centre - 0.5 * (c[2] + c[3]), along)) <= reach + 1e-4
        start = shapely.Polygon(V.footprint(s.start))
        dist = shapely.distance(shapely.polygons(np.stack([o.polygon for o in s.obstacles])), start)
        assert dist.min() >= 0.3 - 1e-4


def test_lots_are_placed_by_quarter_turns_with_tight_bounds(scenes_by_case):
    for s in scenes_by_case[("complex", "perpendicular")]:
        edges = np.diff(np.concatenate([s.target.corners, s.target.corners[:1]]), axis=0)
        assert np.all(np.min(np.abs(edges), axis=1) < 1e-6)  # every slot edge axis-aligned
        pts = np.concatenate([o.polygon for o in s.obstacles if o.kind == "wall"])
        box = np.concatenate([pts.min(axis=0), pts.max(axis=0)])
        assert np.allclose(box, s.bounds, atol=1e-6)  # walls span the lot and end on its bounds


# --- scene_problems catches broken scenes ---------------------------------------------------

@pytest.fixture
def scene():
    return generate_scenes("complex", "perpendicular", 1, 4)[0]


def test_problems_obstacle_on_target(scene):
    broken = copy.deepcopy(scene)
    car = next(i for i, o in enumerate(broken.obstacles) if o.kind == "car")
    p = broken.obstacles[car].polygon
    broken.obstacles[car].polygon = p - p.mean(axis=0) + broken.target.corners.mean(axis=0)
    problems = scene_problems(broken)
    assert any(f"obstacle {car} (car) intersects the target slot" in q for q in problems)
    assert any("parked target footprint" in q for q in problems)


def test_problems_target_out_of_bev_and_bounds(scene):
    broken = copy.deepcopy(scene)
    heading = broken.start[2]
    shift = 30.0 * np.array([np.cos(heading), np.sin(heading)])
    broken.target.corners = broken.target.corners + shift
    broken.target.pose = broken.target.pose + np.array([*shift, 0.0])
    problems = scene_problems(broken)
    assert any("outside the BEV extent" in q for q in problems)
    assert any("target slot leaves the bounds" in q for q in problems)
    assert scene_problems(scene, bev=BEVConfig(x_min=-2, x_max=2, y_min=-2, y_max=2))  # a tiny BEV


def test_problems_start_on_obstacle_and_footprint_outside_slot(scene):
    broken = copy.deepcopy(scene)
    car = next(o for o in broken.obstacles if o.kind == "car")
    broken.start = np.array([*car.polygon.mean(axis=0), broken.start[2]])
    assert any("intersects the start footprint" in q for q in scene_problems(broken))
    broken = copy.deepcopy(scene)
    broken.target.pose = broken.target.pose + np.array([0.0, 0.0, 0.5])
    assert any("not inside the target slot" in q for q in scene_problems(broken))
    broken = copy.deepcopy(scene)
    target = next(i for i, s in enumerate(broken.slots) if np.allclose(s.corners, broken.target.corners))
    broken.slots[target].occupied = True
    assert scene_problems(broken) == [f"slot {target} is the target slot but is marked occupied"]


def test_problems_obstacle_outside_bounds(scene):
    broken = copy.deepcopy(scene)
    broken.obstacles[0].polygon = broken.obstacles[0].polygon + 200.0
    assert "obstacle 0 (" in " ".join(scene_problems(broken))
    assert re.search(r"obstacle 0 \(\w+\) leaves the bounds", " ".join(scene_problems(broken)))


# --- arguments --------------------------------------------------------------------------------

@pytest.mark.parametrize("args, words", [
    (("hard", "perpendicular", 3, 0), "unknown difficulty"),
    (("real", "perpendicular", 3, 0), "unknown difficulty"),
    (("normal", "diagonal", 3, 0), "unknown slot type"),
    (("normal", "unknown", 3, 0), "unknown slot type"),
    (("normal", "parallel", 0, 0), "count"),
    (("normal", "parallel", -2, 0), "count"),
    (("normal", "parallel", 2.5, 0), "count"),
    (("normal", "parallel", True, 0), "count"),
    (("normal", "parallel", 3, -1), "seed"),
    (("normal", "parallel", 3, "7"), "seed"),
])
def test_bad_arguments_raise_input_error(args, words):
    with pytest.raises(InputError, match=words):
        generate_scenes(*args)
