"""The waypoint baselines' adapter (points -> gear segments) on the expert's own paths.

The expert's paths of generated scenes, sampled as a waypoint method is trained to emit them
(:func:`~multipark.model.baselines.waypoint_path.gt_path`, ``ModelConfig.path_points`` = 30
points), must come back as paths that pass the validity checks and succeed in at least 99 % of
the scenes, with positions only (ParkingE2E, TransParking, TransFuser) and with headings
(ParkingMLP). The former adapter (headings from the motion direction, no curvature bound) passed
about one path in ten (6 of 100 validation scenes with all their expert paths, none of the 8 here), so
the threshold tells the two apart. Measured beyond this test on the 100 validation scenes of
``runs/data/val`` with all 223 expert paths: 222 successful with points, 223 with headings.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from multipark.checks import path_problems
from multipark.data.targets import build_targets
from multipark.expert.planner import ExpertPlanner
from multipark.geometry.se2 import compose
from multipark.metrics.scene_metrics import score_plan
from multipark.model.baselines.waypoint_path import chunk_output, gt_path, points_to_chunks
from multipark.model.config import ModelConfig
from multipark.model.paths import rollout_paths
from multipark.plan import Path, Plan, Segment
from multipark.scenes import generator as gen

CONFIG = ModelConfig()
MIN_SUCCESS = 0.99  # share of scenes whose every expert path, through the adapter, is valid and succeeds


@pytest.fixture(scope="module")
def expert_paths() -> list[tuple]:
    """``(scene, world segments)`` of every expert solution (the selected path and its candidates) of the first
    solved scene per difficulty and slot type (seed 3), paths with at most ``N_s`` segments."""
    planner = ExpertPlanner(time_limit=10.0)
    out = []
    for difficulty in ("normal", "complex", "extreme"):
        for slot_type in ("perpendicular", "parallel", "angled"):
            for scene in gen.generate_scenes(difficulty, slot_type, 3, 3):
                plan = planner.plan(scene)
                if plan.ok:
                    for path in [plan.path] + [c.path for c in plan.candidates]:
                        if len(path.segments) <= CONFIG.n_segments:
                            out.append((scene, [(s.gear, s.poses) for s in path.segments]))
                    break
    return out


def _through_adapter(scene, segments, with_yaw: bool) -> tuple[dict, np.ndarray, np.ndarray]:
    """The path as a waypoint method emits it -> adapter -> plan, scored; also the last point and the GT end pose
    (ego frame)."""
    t = build_targets(segments, np.asarray(scene.start, dtype=float), CONFIG.n_segments, CONFIG.n_pieces)
    batch = {"gt_gear": torch.from_numpy(t["gt_gear"])[None], "gt_waypoints": torch.from_numpy(t["gt_waypoints"])[None]}
    points = gt_path(batch, CONFIG.path_points)[0, 1:].double().numpy()  # (30, 3)
    chunks = points_to_chunks(points[:, :2], CONFIG.n_segments, CONFIG.n_pieces, CONFIG.kappa_max,
                              yaw=points[:, 2] if with_yaw else None)
    out = chunk_output([[chunks]], CONFIG, torch.zeros(1))  # float32, as the models' generate
    out["score"] = torch.ones(1, 1)
    cand = rollout_paths(out, 0)[0]
    start = np.asarray(scene.start, dtype=float)
    path = Path([Segment(s.gear, compose(start, s.poses)) for s in cand.path.segments])
    path.segments[0].poses[0] = start
    row = score_plan(scene, Plan(scene_id=scene.id, ok=True, path=path))
    row["problems"] = path_problems(path, scene)
    end_gt = t["gt_waypoints"][len(segments) - 1, -1]
    return row, cand.path.final_pose(), np.array([points[-1, 0], points[-1, 1], end_gt[2]])


@pytest.mark.parametrize("with_yaw", [False, True], ids=["points", "points+yaw"])
def test_expert_paths_sampled_as_waypoints_come_back_valid_and_successful(expert_paths, with_yaw):
    assert len({s.id for s, _ in expert_paths}) >= 8 and len(expert_paths) >= 15
    failed, end_err, yaw_err = set(), [], []
    for scene, segments in expert_paths:
        row, final, end = _through_adapter(scene, segments, with_yaw)
        if row["problems"] or not row["success"]:
            failed.add(scene.id)
        end_err.append(float(np.hypot(*(final[:2] - end[:2]))))
        yaw_err.append(abs(np.degrees(np.arctan2(np.sin(final[2] - end[2]), np.cos(final[2] - end[2])))))
    scenes = {s.id for s, _ in expert_paths}
    assert 1.0 - len(failed) / len(scenes) >= MIN_SUCCESS, f"{len(failed)} of {len(scenes)} scenes fail: {sorted(failed)}"
    assert max(end_err) < 0.05, end_err  # the path ends at the last point
    assert max(yaw_err) < (0.5 if with_yaw else 3.0), yaw_err  # the final heading: the method's, or the fit's


def test_adapter_keeps_the_curvature_bound_on_too_tight_points():
    a = np.linspace(0.0, np.pi, 16)[1:]
    circle = np.stack([2.0 * np.sin(a), 2.0 - 2.0 * np.cos(a)], axis=1)  # radius 2 m: twice as tight as allowed
    chunks = points_to_chunks(circle, 8, 16, kappa_max=0.25)
    assert len(chunks) == 1 and chunks[0][0] == 1
    assert np.abs(chunks[0][2]).max() <= 0.25


def test_adapter_refuses_bad_points():
    with pytest.raises(ValueError, match="finite"):
        points_to_chunks(np.array([[1.0, np.nan]]), 8, 16)
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        points_to_chunks(np.zeros((3, 3)), 8, 16)
    with pytest.raises(ValueError, match="yaw"):
        points_to_chunks(np.ones((3, 2)), 8, 16, yaw=np.zeros(2))


def test_parking_mlp_generate_fits_its_regressed_headings(monkeypatch):
    from multipark.model.build import build_model
    from tests.test_model_batches import tiny_config

    model = build_model(tiny_config(kind="parkingmlp", path_points=10, n_paths=2)).eval()
    a = np.linspace(0.0, 1.0, 11)[1:]
    arc = torch.tensor(np.stack([5.0 * np.sin(a), 5.0 - 5.0 * np.cos(a), a], axis=1), dtype=torch.float32)

    def regress(yaw_shift: float):
        poses = arc.expand(1, 2, 10, 3).clone()
        poses[..., 2] += yaw_shift  # the headings only: the points stay
        return lambda scene: {"path_poses": poses, "path_logits": torch.tensor([[1.0, 0.0]]),
                              "occ_logits": scene["occ_logits"], "psd_logits": scene["psd_logits"]}

    bev, target = torch.zeros(1, 3, 32, 32), torch.zeros(1, 3)
    final = []
    for shift in (0.0, 0.1):
        monkeypatch.setattr(model, "regress", regress(shift))
        final.append(float(model.generate(bev, target)["final_pose"][0, 0, 2]))
    assert abs(final[0] - 1.0) < 0.01  # a 1 rad arc of radius 5 m, its heading at the end
    assert final[1] - final[0] > 0.03, final  # the regressed headings are used, not thrown away


def test_the_fit_jacobian_is_the_derivative_of_its_residuals():
    from multipark.model.baselines.path_fit import _Problem

    rng = np.random.default_rng(0)
    first = np.cumsum(np.concatenate([[[0.0, 0.0]], rng.uniform(0.3, 0.6, (5, 2)) * [1.0, 0.3]]), axis=0)
    second = np.cumsum(np.concatenate([first[-1:], -rng.uniform(0.3, 0.6, (4, 2)) * [1.0, 0.5]]), axis=0)
    for yaws in (None, [rng.normal(size=5), rng.normal(size=4)]):
        problem = _Problem([first, second], [1, -1], yaws, 6)
        theta = np.concatenate([[2.0], rng.uniform(-0.25, 0.25, 6), [1.5], rng.uniform(-0.25, 0.25, 6)])
        steps = 1e-6 * np.eye(len(theta))
        numeric = np.stack([(problem.residuals(theta + e) - problem.residuals(theta - e)) / 2e-6 for e in steps], 1)
        assert np.abs(problem.jacobian(theta) - numeric).max() < 1e-6
