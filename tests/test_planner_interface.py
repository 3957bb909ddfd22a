"""One planner interface: the expert and the learned planners behind ``Planner``, driven by ``plan_scenes``;
what a learned planner refuses before it plans (another vehicle, a start off the scene or in an obstacle)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from multipark.expert.planner import ExpertPlanner
from multipark.planner.base import Planner
from multipark.planner.learned import LearnedPlanner
from multipark.planner.run import plan_scenes
from multipark.planner.start_check import same_vehicle, start_overlaps
from multipark.vehicle import Vehicle
from tests.helpers import assert_one_line_error, run_cli, scene_dict, simple_scene


@pytest.fixture(scope="module")
def learned() -> LearnedPlanner:
    return LearnedPlanner(decoding="rollout")


def test_every_planner_implements_the_interface(learned):
    for planner in (ExpertPlanner(time_limit=2.0), learned):
        assert isinstance(planner, Planner) and planner.name in ("expert", "multipark")


def test_plan_scenes_keeps_the_order_in_one_and_in_two_processes(learned):
    scenes = [simple_scene(f"s-{i}") for i in range(3)]
    scenes[1].start = np.array([-6.0, 2.5, 0.0])
    one = plan_scenes(learned, scenes, progress=False)
    assert [p.scene_id for p in one] == ["s-0", "s-1", "s-2"]
    expert = ExpertPlanner(time_limit=3.0)
    two = plan_scenes(expert, scenes[:2], workers=2, progress=False)
    assert [p.scene_id for p in two] == ["s-0", "s-1"] and all(p.ok for p in two)


def test_a_start_in_an_obstacle_or_off_the_scene_is_not_planned(learned):
    inside = simple_scene("in-car")
    inside.start = np.array([-3.5, -3.9, np.pi / 2])  # the rear axle inside the parked car's slot
    off = simple_scene("off")
    off.start = np.array([9.5, 3.0, 0.0])  # the nose past the bounds' xmax = 10
    free = simple_scene("free")
    plans = {p.scene_id: p for p in plan_scenes(learned, [inside, off, free], progress=False)}
    assert not plans["in-car"].ok and "occupied" in plans["in-car"].error
    assert not plans["off"].ok and "bounds" in plans["off"].error
    assert plans["free"].ok
    for scene in (inside, off):  # the expert refuses them too
        assert not ExpertPlanner(time_limit=1.0).plan(scene).ok


def test_start_overlap_reads_the_raster(learned):
    f = learned.features(simple_scene())
    occ = f["bev"][0, 0].numpy().copy()
    assert not start_overlaps(occ, learned.bev, learned.vehicle)
    occ[99, 80] = 1.0  # the cell at the rear axle
    assert start_overlaps(occ, learned.bev, learned.vehicle)


def test_another_vehicle_is_refused(learned, capsys, tmp_path):
    scene = simple_scene()
    scene.vehicle = dataclasses.replace(Vehicle(), wheelbase=3.2)
    assert not same_vehicle(scene.vehicle, learned.vehicle)
    plan = learned.plan(scene)
    assert not plan.ok and "vehicle" in plan.error
    d = scene_dict()
    d["vehicle"] = {**Vehicle().to_dict(), "width": 2.3}
    (tmp_path / "s.json").write_text(json.dumps({"version": 1, "scenes": [d]}))
    code, _, err = run_cli(capsys, "plan", tmp_path / "s.json", "--out", tmp_path / "p.json", "--no-progress")
    line = assert_one_line_error(code, err)
    assert "vehicle" in line and "test-000" in line and not (tmp_path / "p.json").exists()


def test_each_decoding_defaults_to_every_query_of_a_gear(learned):
    from multipark.planner.learned import BEAM_TOP_K, ROLLOUT_TOP_K, default_top_k

    assert learned.top_k == ROLLOUT_TOP_K == 15  # every query of a gear of the shipped model
    beam = LearnedPlanner(decoding="beam")
    assert beam.top_k == BEAM_TOP_K == beam.beam.config.first_branch == 15
    assert LearnedPlanner(decoding="beam", top_k=4).beam.config.first_branch == 4
    assert LearnedPlanner(decoding="rollout", top_k=2).top_k == 2
    plan = learned.plan(simple_scene())
    assert plan.ok and len(plan.candidates) <= 2 * ROLLOUT_TOP_K
    with pytest.raises(ValueError, match="top_k"):
        LearnedPlanner(decoding="rollout", top_k=0)
    assert default_top_k("rollout", 1) == 1 and default_top_k("rollout", 8) == 8  # never more than the queries
    assert default_top_k("beam", 15) == 15 and default_top_k("beam", 2) == 2
