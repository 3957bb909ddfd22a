"""The procedural garage scene engine: ``generate_scenes(difficulty, slot_type, count, seed)``.

Scenes come in lots: lot ``k`` (a garage drawn by :func:`~.lot.build_lot`, placed in the world
by :mod:`.placement`) yields the ``TARGETS_PER_LOT`` scenes ``i = k·TARGETS_PER_LOT + j``, one per
free target slot ``j`` of its target row, each with its own start pose (:mod:`.start`).
Everything of lot ``k`` is drawn from ``numpy.random.default_rng([seed, k, difficulty code,
slot-type code, attempt])``, so scene ``i`` depends only on ``(difficulty, slot_type, seed, i)``
(and the vehicle and BEV extent): the first ``k`` scenes of a longer run equal a run of ``k``.

Every scene is checked with :func:`~.validate.scene_problems`; a lot with a target for which no
start is found, or with any problem, is redrawn with the next ``attempt``, never emitted.

Scene ids are ``f"{difficulty}-{slot_type}-{seed:04d}-{i:06d}"`` with the lot's actual slot
type; a "mixed" run (which draws the type per lot) adds ``-mixed`` before the index,
``f"{difficulty}-{slot_type}-{seed:04d}-mixed-{i:06d}"``, so ids of different runs never collide.

In every generated scene, ``target.corners`` (and each slot's corners) are counter-clockwise
with the slot's back edge first (corners 0, 1) and its entrance edge, on the aisle, last
(corners 2, 3). ``slots`` lists the target row first, then the row across the aisle.
``target.pose`` puts the footprint centre on the slot centre: nose toward the aisle for
perpendicular and angled slots (reverse-in), along the aisle for parallel ones.
"""

from __future__ import annotations

import numpy as np

from multipark.bev.config import BEVConfig
from multipark.io.errors import InputError
from multipark.scenes.levels import GENERATED_SLOT_TYPES, LEVELS, REQUESTABLE_SLOT_TYPES, StartSampling, get_level
from multipark.scenes.lot import Lot, LotStyle, build_lot
from multipark.scenes.model import Obstacle, Scene, Slot, Target
from multipark.scenes.placement import Placement, draw_placement
from multipark.scenes.start import StartSampler
from multipark.scenes.validate import scene_problems
from multipark.vehicle import DEFAULT_VEHICLE, Vehicle

TARGETS_PER_LOT = 3  # scenes (target slots, each with its own start) drawn from one lot
MAX_ATTEMPTS = 50  # redraws of one lot before giving up (a bug, never seen in practice)

_DIFFICULTY_CODES = {"normal": 0, "complex": 1, "extreme": 2}
_SLOT_TYPE_CODES = {"perpendicular": 0, "parallel": 1, "angled": 2, "mixed": 3}


def _check_arguments(difficulty, slot_type, count, seed) -> None:
    get_level(difficulty)
    if not isinstance(slot_type, str) or slot_type not in REQUESTABLE_SLOT_TYPES:
        raise InputError(f"unknown slot type {slot_type!r}, expected one of {', '.join(REQUESTABLE_SLOT_TYPES)}")
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count <= 0:
        raise InputError(f"count must be a positive integer, got {count!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")


def _scene(lot: Lot, placement: Placement, j: int, start: np.ndarray, scene_id: str, difficulty: str,
           vehicle: Vehicle) -> Scene:
    """Scene for target ``j`` of ``lot``, in the world frame."""
    slots = placement.points(lot.slots)
    obstacles = placement.points(lot.obstacles)
    return Scene(
        id=scene_id,
        difficulty=difficulty,
        slot_type=lot.slot_type,
        start=placement.poses(start),
        target=Target(pose=placement.poses(lot.target_poses[j]), corners=slots[lot.targets[j]].copy()),
        slots=[Slot(corners=c, occupied=bool(o)) for c, o in zip(slots, lot.occupied)],
        obstacles=[Obstacle(kind=k, polygon=p) for k, p in zip(lot.obstacle_kinds, obstacles)],
        bounds=placement.box(lot.bounds),
        vehicle=vehicle,
        vehicle_given=vehicle != DEFAULT_VEHICLE,
    )


def lot_scenes(difficulty: str, slot_type: str, seed: int, lot_index: int, vehicle: Vehicle = DEFAULT_VEHICLE,
               bev: BEVConfig = BEVConfig(), style: LotStyle = LotStyle(),
               sampling: StartSampling = StartSampling()) -> list[Scene]:
    """The ``TARGETS_PER_LOT`` scenes of lot ``lot_index`` (scenes ``lot_index·TARGETS_PER_LOT + j``).

    Raises:
        InputError: bad arguments (as for :func:`generate_scenes`, and a negative ``lot_index``).
        RuntimeError: no valid lot in ``MAX_ATTEMPTS`` draws (sizes that cannot work).
    """
    _check_arguments(difficulty, slot_type, 1, seed)
    if isinstance(lot_index, bool) or not isinstance(lot_index, (int, np.integer)) or lot_index < 0:
        raise InputError(f"lot index must be a non-negative integer, got {lot_index!r}")
    level = get_level(difficulty)
    last: list[str] = []
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng([seed, lot_index, _DIFFICULTY_CODES[difficulty], _SLOT_TYPE_CODES[slot_type],
                                     attempt])
        actual = str(rng.choice(GENERATED_SLOT_TYPES)) if slot_type == "mixed" else slot_type
        lot = build_lot(rng, level, actual, vehicle, TARGETS_PER_LOT, style)
        placement = draw_placement(rng, lot.bounds)
        sampler = StartSampler(lot, vehicle, bev, sampling)
        scenes = []
        for j in range(TARGETS_PER_LOT):
            start = sampler.sample(rng, j)
            if start is None:
                last = [f"no start pose found for target {j}"]
                break
            i = lot_index * TARGETS_PER_LOT + j
            sid = f"{difficulty}-{actual}-{seed:04d}-{'mixed-' if slot_type == 'mixed' else ''}{i:06d}"
            scene = _scene(lot, placement, j, start, sid, difficulty, vehicle)
            last = scene_problems(scene, bev)
            if last:
                break
            scenes.append(scene)
        else:
            return scenes
    raise RuntimeError(f"no valid {difficulty} {slot_type} lot {lot_index} for seed {seed} in {MAX_ATTEMPTS} draws; "
                       f"last problem: {'; '.join(last)}")


def generate_scenes(difficulty: str, slot_type: str, count: int, seed: int, vehicle: Vehicle = DEFAULT_VEHICLE,
                    bev: BEVConfig = BEVConfig()) -> list[Scene]:
    """``count`` valid garage scenes, deterministic in ``(difficulty, slot_type, seed)``.

    Args:
        difficulty: "normal" | "complex" | "extreme".
        slot_type: "perpendicular" | "parallel" | "angled" | "mixed" (type drawn per lot).
        count: number of scenes, > 0.
        seed: non-negative integer.
        vehicle: the ego vehicle (slot sizes scale with it).
        bev: the BEV extent every target must lie in, seen from its start.

    Returns:
        Scenes ``0 … count−1``; scene ``i`` depends only on the arguments and ``i``.

    Raises:
        InputError: an unknown difficulty or slot type, a non-positive count or a negative seed.
    """
    _check_arguments(difficulty, slot_type, count, seed)
    seed, count = int(seed), int(count)
    scenes: list[Scene] = []
    lot_index = 0
    while len(scenes) < count:
        scenes.extend(lot_scenes(difficulty, slot_type, seed, lot_index, vehicle, bev)[: count - len(scenes)])
        lot_index += 1
    return scenes


__all__ = ["LEVELS", "TARGETS_PER_LOT", "generate_scenes", "lot_scenes"]
