"""Difficulty levels of the procedural garages and the start-pose sampling ranges.

The three levels follow HOPE (Jiang et al. 2025, "Hybrid Policy Path Planner for Diverse
Parking Scenarios"), whose levels the MultiPark paper cites (ISO 20900, GB/T 41630-2022).
HOPE's numbers, in terms of the vehicle width ``W`` and length ``L`` (DESIGN.md §1):

    ==========================================  ============  ============  ============
    quantity                                    normal        complex       extreme
    ==========================================  ============  ============  ============
    slot width across a perpendicular/angled    W+0.85…1.20   W+0.40…0.85   W+0.25…0.40
    parallel slot length                        1.25L…+0.5    L+0.9…1.25L   L+0.6…L+0.9
    aisle width, perpendicular & angled         7.0 m         6.0 m         5.0 m
    aisle width, parallel                       4.5 m         4.0 m         3.5 m
    obstacles across the aisle (at most)        3             5             8
    ==========================================  ============  ============  ============

Pillars beside the target slot, walls and curbs appear in complex and extreme only.
Every other field of :class:`Level` (slot depths, occupancy, pillar spacing, the least
number of obstacles across the aisle) is this project's choice and says so in its comment.

Aisle widening
--------------
HOPE's vehicle turns on 3.0 m, the default vehicle on 4.0 m. The slot sizes define the levels
and stay; the aisle widths may be widened where the expert planner shows that the default
vehicle cannot park at all with HOPE's width. A widening goes into ``aisle_widening_bay`` /
``aisle_widening_parallel`` of the level below, and is recorded here with its evidence
(expert solve rate before and after, command and seed):

- none so far: every level uses HOPE's aisle widths.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from multipark.io.errors import InputError

BAY_TYPES = ("perpendicular", "angled")  # slot types whose slots are entered across the aisle
GENERATED_SLOT_TYPES = ("perpendicular", "parallel", "angled")  # what a generated lot may hold
REQUESTABLE_SLOT_TYPES = GENERATED_SLOT_TYPES + ("mixed",)  # "mixed": the type is drawn per lot


@dataclass(frozen=True)
class Level:
    """One difficulty level; ranges are ``(low, high)`` and sampled uniformly per lot."""

    name: str  # "normal" | "complex" | "extreme"
    slot_width_margin: tuple[float, float]  # HOPE: perpendicular/angled slot width across the slot minus W [m]
    parallel_length_low: tuple[float, float]  # HOPE: shortest parallel slot = a·L + b, as (a, b)
    parallel_length_high: tuple[float, float]  # HOPE: longest parallel slot = a·L + b, as (a, b)
    aisle_width_bay: float  # HOPE: aisle width in front of perpendicular and angled slots [m]
    aisle_width_parallel: float  # HOPE: aisle width beside parallel slots [m]
    max_across_aisle: int  # HOPE: most obstacles (parked cars, boxes) across the aisle
    min_across_aisle: int  # ours: fewest obstacles across the aisle
    occupancy: tuple[float, float]  # ours: share of the non-target slots of the target row holding a car
    bay_depth_margin: tuple[float, float]  # ours: bay slot length along its axis minus (L + W·|cot θ|) [m]
    parallel_depth_margin: tuple[float, float]  # ours: parallel slot depth across the aisle minus W [m]
    structures: bool  # HOPE: pillars beside slots, walls and curbs behind the rows
    pillar_group: tuple[int, int]  # ours: slots between two pillar gaps (inclusive range), if structures
    aisle_widening_bay: float = 0.0  # added to aisle_width_bay for the 4.0 m-radius vehicle [m]; see module doc
    aisle_widening_parallel: float = 0.0  # added to aisle_width_parallel [m]; see module doc

    def aisle_width(self, slot_type: str) -> float:
        """The aisle width used for ``slot_type`` (HOPE's plus any documented widening) [m]."""
        if slot_type == "parallel":
            return self.aisle_width_parallel + self.aisle_widening_parallel
        if slot_type in BAY_TYPES:
            return self.aisle_width_bay + self.aisle_widening_bay
        raise InputError(f"unknown slot type {slot_type!r}, expected one of {', '.join(GENERATED_SLOT_TYPES)}")

    def slot_width_range(self, vehicle_width: float) -> tuple[float, float]:
        """Perpendicular/angled slot width across the slot, ``(low, high)`` [m]."""
        lo, hi = self.slot_width_margin
        return vehicle_width + lo, vehicle_width + hi

    def parallel_length_range(self, vehicle_length: float) -> tuple[float, float]:
        """Parallel slot length along the aisle, ``(low, high)`` [m]."""
        (a0, b0), (a1, b1) = self.parallel_length_low, self.parallel_length_high
        return a0 * vehicle_length + b0, a1 * vehicle_length + b1


LEVELS: Mapping[str, Level] = MappingProxyType({
    "normal": Level(
        name="normal",
        slot_width_margin=(0.85, 1.20),
        parallel_length_low=(1.25, 0.0),
        parallel_length_high=(1.25, 0.5),
        aisle_width_bay=7.0,
        aisle_width_parallel=4.5,
        max_across_aisle=3,
        min_across_aisle=1,
        occupancy=(0.3, 0.6),
        bay_depth_margin=(0.5, 0.9),
        parallel_depth_margin=(0.45, 0.65),
        structures=False,
        pillar_group=(3, 3),
    ),
    "complex": Level(
        name="complex",
        slot_width_margin=(0.40, 0.85),
        parallel_length_low=(1.0, 0.9),
        parallel_length_high=(1.25, 0.0),
        aisle_width_bay=6.0,
        aisle_width_parallel=4.0,
        max_across_aisle=5,
        min_across_aisle=2,
        occupancy=(0.55, 0.85),
        bay_depth_margin=(0.35, 0.6),
        parallel_depth_margin=(0.35, 0.5),
        structures=True,
        pillar_group=(2, 3),
    ),
    "extreme": Level(
        name="extreme",
        slot_width_margin=(0.25, 0.40),
        parallel_length_low=(1.0, 0.6),
        parallel_length_high=(1.0, 0.9),
        aisle_width_bay=5.0,
        aisle_width_parallel=3.5,
        max_across_aisle=8,
        min_across_aisle=4,
        occupancy=(0.8, 1.0),
        bay_depth_margin=(0.25, 0.4),
        parallel_depth_margin=(0.25, 0.4),
        structures=True,
        pillar_group=(2, 2),
    ),
})
"""The three generated levels by name (read-only)."""


def get_level(name: str) -> Level:
    """The level called ``name``.

    Raises:
        InputError: ``name`` is not a generated level.
    """
    if not isinstance(name, str) or name not in LEVELS:
        raise InputError(f"unknown difficulty {name!r}, expected one of {', '.join(LEVELS)}")
    return LEVELS[name]


@dataclass(frozen=True)
class StartSampling:
    """HOPE's start-pose ranges: in the aisle, near the target slot, roughly along the aisle."""

    along_bay: float = 7.5  # HOPE: footprint centre at most this far along the aisle from a bay slot [m]
    along_parallel: float = 9.0  # HOPE: same for a parallel slot [m]
    heading_deviation: float = 0.5 * math.pi  # HOPE: |heading − aisle direction| at most [rad]
    obstacle_margin: float = 0.3  # clearance of the start footprint to obstacles and to the bounds [m]
    batch: int = 48  # candidates drawn per rejection round
    rounds: int = 8  # rejection rounds before the lot is redrawn

    def along(self, slot_type: str) -> float:
        """Along-aisle range for ``slot_type`` [m]."""
        return self.along_parallel if slot_type == "parallel" else self.along_bay
