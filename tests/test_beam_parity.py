"""The array beam search against the per-chain one it replaced: the same candidates, in the same order.

:class:`_ReferenceBeam` is the beam decoder as it was before the search ran on arrays (commit
b685191, ``multipark/planner/beam.py``): one ``_Chain`` object per chain, ``chunk_to_poses`` per
segment, every new segment tested, on selectors whose footprint checkers run without the
distance pre-test (:class:`~multipark.collision.grid.CellFootprintChecker`, ``discs``), as they
did then. Both decode generated scenes of each level with the shipped checkpoint; the
candidates must be the same paths (poses within 1e-6 m / rad, the same gears and pose counts),
with the same scores, in the same order.
"""

from __future__ import annotations

import copy
import warnings
from dataclasses import dataclass, field, replace

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from multipark.bev.raster import BEVExtentWarning
from multipark.collision.grid import CellFootprintChecker
from multipark.data.chunks import chunk_to_poses
from multipark.geometry.integrate import integrate_chunk
from multipark.plan import Candidate, Path, Segment
from multipark.planner.beam import BeamConfig, BeamDecoder
from multipark.planner.learned import LearnedPlanner
from multipark.planner.selection import CandidateSelector, SelectionConfig
from multipark.planner.start_check import start_overlaps
from multipark.scenes.generator import generate_scenes

POSE_TOL = 1e-5  # [m], [rad]: float32 decoding of differently sized batches differs by ~1e-7 a chunk, summed along a path


@dataclass
class _Chain:
    segments: list[Segment] = field(default_factory=list)
    logp: float = 0.0
    safe: bool = True
    alive: bool = True
    start: np.ndarray = field(default_factory=lambda: np.zeros(3))
    miss: float = 0.0

    @property
    def end(self) -> np.ndarray:
        return self.segments[-1].poses[-1] if self.segments else np.zeros(3)

    @property
    def gear(self) -> int:
        return self.segments[-1].gear


class _ReferenceBeam:
    """The per-chain beam search (module docstring), kept here as the reference."""

    def __init__(self, model, config: BeamConfig = BeamConfig()):
        self.model, self.config = model, config

    def _key(self, chain: _Chain) -> float:
        k = chain.logp
        if not chain.safe:
            k -= self.config.unsafe_penalty
        if not chain.alive and chain.miss > 0.0:
            k -= self.config.miss_penalty + chain.miss
        return k

    def _extend(self, chain: _Chain, gear: int, ds: float, kappa: np.ndarray, logp: float) -> _Chain:
        poses = chunk_to_poses(chain.end, ds, kappa, gear, max_step=self.config.max_step)
        start = integrate_chunk(chain.start, ds, kappa, gear)[-1]
        return _Chain(chain.segments + [Segment(gear, poses)], chain.logp + logp, chain.safe, True, start)

    @staticmethod
    def _check(grown: list[_Chain], selector: CandidateSelector) -> list[_Chain]:
        todo = [c for c in grown if c.safe]
        tested = selector.segments_safe([c.segments[-1].poses for c in todo], clear=selector.prunes_by_clear)
        for c, ok in zip(todo, tested):
            c.safe = bool(ok)
        return grown

    def _prune(self, chains: list[_Chain]) -> list[_Chain]:
        keys = [self._key(c) for c in chains]
        order = sorted(range(len(chains)), key=lambda j: -keys[j])
        return [chains[j] for j in order[: self.config.width]]

    @torch.no_grad()
    def decode(self, bev, target_pose, selectors, scene=None) -> list[list[Candidate]]:
        cfg, mcfg = self.config, self.model.config
        pad = mcfg.pad_index
        b = bev.shape[0]
        targets = target_pose.double().cpu().numpy()
        scene = self.model.encode(bev, target_pose) if scene is None else scene
        d = self.model.decode(scene, bev.new_zeros(b, 1, 3))
        logp = F.log_softmax(d["score_logits"][:, 0].double(), dim=-1).cpu().numpy()
        ds, kappa = d["ds"][:, 0].double().cpu().numpy(), d["kappa"][:, 0].double().cpu().numpy()
        beams: list[list[_Chain]] = []
        for i in range(b):
            first = []
            for row, gear in ((0, 1), (1, -1)):
                for q in np.argsort(-logp[i, row, :pad], kind="stable")[: cfg.first_branch]:
                    first.append(self._extend(_Chain(), gear, ds[i, row, q], kappa[i, row, q], logp[i, row, q]))
            beams.append(self._prune(self._check(first, selectors[i])))
        live_only = bool(getattr(self.model, "decode_live_only", False))
        for _ in range(1, cfg.max_segments or mcfg.n_segments):
            if not any(c.alive for beam in beams for c in beam):
                break
            cols = [list(range(len(beam))) for beam in beams]
            if live_only:
                cols = [list(np.cumsum([c.alive for c in beam]) - 1) for beam in beams]
            w = max(max(col, default=0) + 1 for col in cols)
            starts = np.zeros((b, w, 3))
            for i, beam in enumerate(beams):
                for k, c in enumerate(beam):
                    if c.alive or not live_only:
                        starts[i, cols[i][k]] = c.start
            d = self.model.decode(scene, torch.as_tensor(starts, dtype=bev.dtype, device=bev.device))
            logp = F.log_softmax(d["score_logits"].double(), dim=-1).cpu().numpy()
            valid = d["valid_logits"].double().cpu().numpy()
            ds, kappa = d["ds"].double().cpu().numpy(), d["kappa"].double().cpu().numpy()
            for i, beam in enumerate(beams):
                grown: list[_Chain] = []
                new: list[_Chain] = []
                for k, c in enumerate(beam):
                    if not c.alive:
                        grown.append(c)
                        continue
                    gear = -c.gear
                    row = 0 if gear > 0 else 1
                    col = cols[i][k]
                    lp, vl = logp[i, col, row], valid[i, col, row]
                    best = int(np.argmax(lp))
                    stop = -float(np.logaddexp(0.0, vl[best])) if best != pad and vl[best] < 0.0 else float(lp[pad])
                    grown.append(_Chain(c.segments, c.logp + stop, c.safe, False, c.start,
                                        selectors[i].miss(c.end, targets[i])))
                    order = [q for q in np.argsort(-lp[:pad], kind="stable") if vl[q] >= 0.0][: cfg.branch]
                    new += [self._extend(c, gear, ds[i, col, row, q], kappa[i, col, row, q], lp[q]) for q in order]
                    grown += new[len(new) - len(order):]
                self._check(new, selectors[i])
                beams[i] = self._prune(grown)
        out = []
        for i, beam in enumerate(beams):
            for c in beam:
                c.alive = False
            lp = np.array([c.logp for c in beam])
            score = np.exp(lp - lp.max())
            score /= score.sum()
            cands = [Candidate(float(s), Path(c.segments)) for s, c in zip(score, beam)]
            order, _ = selectors[i].rank(cands, targets[i], passed=[c.safe for c in beam])
            out.append([cands[j] for j in order])
        return out


@pytest.fixture(scope="module")
def planner():
    return LearnedPlanner(None)  # the shipped checkpoint, as the planner runs it


@pytest.fixture(scope="module")
def inputs(planner):
    """Network inputs of 10 generated scenes per level whose start the planner accepts."""
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BEVExtentWarning)
        for level in ("normal", "complex", "extreme"):
            feats = [planner.features(s) for s in generate_scenes(level, "mixed", 12, seed=5)]
            feats = [f for f in feats if not start_overlaps(f["bev"][0, 0].numpy(), planner.bev, planner.vehicle)]
            assert len(feats) >= 10, level
            out += [(level, f) for f in feats[:10]]
    return out


def _same(a: list[Candidate], b: list[Candidate]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert abs(x.score - y.score) <= 1e-12
        assert [s.gear for s in x.path.segments] == [s.gear for s in y.path.segments]
        for s, t in zip(x.path.segments, y.path.segments):
            assert s.poses.shape == t.poses.shape
            assert np.abs(s.poses - t.poses).max() <= POSE_TOL


def _selectors(planner, feats, config=SelectionConfig(), pre_test=True):
    """Per scene, the planner's selector; without ``pre_test``, with the footprint checkers as they were."""
    out = []
    for f in feats:
        occ = planner.selection_occ(f)
        sel = CandidateSelector(occ, planner.bev, planner.vehicle, config)
        if not pre_test:
            sel._tests = {clear: CellFootprintChecker(occ > 0.5, sel.grid, planner.vehicle,
                                                      config.min_clearance + (sel.reach if clear else 0.0), block=4)
                          for clear in (False, True)}
        out.append(sel)
    return out


def test_the_array_beam_gives_the_reference_candidates_at_batch_one(planner, inputs):
    cfg = replace(planner.beam.config, bound=False, retry_width=None)  # the reference: one search, to the end
    new, ref = BeamDecoder(planner.model, cfg), _ReferenceBeam(planner.model, cfg)
    levels = set()
    for level, f in inputs:
        scene = planner.model.encode(f["bev"], f["target_pose"])
        _same(new.decode(f["bev"], f["target_pose"], _selectors(planner, [f]), scene=scene)[0],
              ref.decode(f["bev"], f["target_pose"], _selectors(planner, [f], pre_test=False), scene=scene)[0])
        levels.add(level)
    assert levels == {"normal", "complex", "extreme"}


@pytest.mark.parametrize("live_only", [False, True])
def test_the_array_beam_gives_the_reference_candidates_on_a_batch(planner, inputs, live_only):
    """All scenes in one decoding; with ``decode_live_only`` (the ONNX Runtime back end's way) too,
    and with ``clear_first`` selectors, so that both tests prune."""
    model = copy.copy(planner.model)  # the same network; the flag on this instance only
    model.decode_live_only = live_only
    cfg = BeamConfig(width=8, branch=3, first_branch=3, max_segments=8, bound=False, retry_width=None)
    feats = [f for _, f in inputs]
    bev, target = torch.cat([f["bev"] for f in feats]), torch.cat([f["target_pose"] for f in feats])
    sel_cfg = SelectionConfig(clear_first=live_only)
    scene = model.encode(bev, target)
    new = BeamDecoder(model, cfg).decode(bev, target, _selectors(planner, feats, sel_cfg), scene=scene)
    ref = _ReferenceBeam(model, cfg).decode(bev, target, _selectors(planner, feats, sel_cfg, False), scene=scene)
    for a, b in zip(new, ref):
        _same(a, b)


class _CountingModel:
    """``model`` whose ``decode`` calls are counted (the beam's segment steps)."""

    def __init__(self, model):
        self._model, self.calls = model, 0

    def __getattr__(self, name):
        return getattr(self._model, name)

    def decode(self, *args, **kwargs):
        self.calls += 1
        return self._model.decode(*args, **kwargs)


@pytest.mark.parametrize("clear_first", [False, True])
def test_the_bound_keeps_the_selected_path_and_ends_the_search_early(planner, inputs, clear_first):
    """The bounded beam selects what the full search selects, in fewer segment steps."""
    sel_cfg = SelectionConfig(clear_first=clear_first)
    bound_cfg = replace(planner.beam.config, retry_width=None)  # one search each
    full_cfg = replace(bound_cfg, bound=False)
    steps_full = steps_bound = 0
    for _, f in inputs:
        scene = planner.model.encode(f["bev"], f["target_pose"])
        counts = []
        best = []
        for cfg in (full_cfg, bound_cfg):
            model = _CountingModel(planner.model)
            beam = BeamDecoder(planner.model, cfg)
            beam.model = model
            best.append(beam.decode(f["bev"], f["target_pose"], _selectors(planner, [f], sel_cfg), scene=scene)[0][0])
            counts.append(model.calls)
        a, b = best
        assert [s.gear for s in a.path.segments] == [s.gear for s in b.path.segments]
        for s, t in zip(a.path.segments, b.path.segments):
            assert np.abs(s.poses - t.poses).max() <= POSE_TOL
        assert counts[1] <= counts[0]
        steps_full += counts[0]
        steps_bound += counts[1]
    assert steps_bound < 0.8 * steps_full  # most scenes park well before the segment budget
