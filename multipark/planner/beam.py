"""Safety-guided beam decoding: the next-segment AR rollout with several queries tried per step.

The paper's rollout (:meth:`multipark.model.multipark_model.MultiPark.rollout`) takes the argmax
query at every segment after the first, and its onboard step then selects the best candidate by
safety and quality (:mod:`multipark.planner.selection`). Beam decoding applies that selection
segment by segment: a chain may continue with any of its gear's ``branch`` best queries, and
after each segment only the ``width`` best chains of a scene are kept. "Best" is, larger first:

    log-probability of the chain (paper Eq. 2, as the rollout scores it)
    − ``unsafe_penalty`` if the chain is not safe: one of its segments fails the first test of
      :class:`~multipark.planner.selection.CandidateSelector` on the raster the network saw — the
      footprint against the occupied OCC cells as whole squares, exactly, at every pose densified
      to the collision metric's 0.1 m (with ``clear_first``, the footprint grown by how far an
      obstacle may overhang its cells); no scene polygon is used
    − ``miss_penalty`` + the endpoint error, if the chain has stopped away from the target.

So a safe chain beats any unsafe one, and among safe chains the network's
probabilities decide. Every chain the rollout can produce is in the search space: the stop
option at each step is scored as the rollout scores it (the padding query's log-probability,
or ``log(1 − validity)`` when the best query is invalid), and a chain continues only with
valid queries. The first segment branches into the ``first_branch`` best queries of each gear,
as the rollout's ``top_k`` does. A chain may have up to ``max_segments`` segments, by default
more than the ``N_s`` the model was trained with: the decoder sees only the scene and the
segment's start, so it can be asked for more moves, and tight aisles need them (measured on a
tuning set, ``benchmarks/bench_beam.py``); ``None`` keeps the rollout's ``N_s``. Each next segment is decoded from the chain's end as the
rollout integrates it (one RK2 step per piece); the paths themselves are integrated densely
(at most 0.25 m steps, joints exact), as :func:`multipark.model.paths.rollout_paths` does.

All scenes of a batch are decoded together: each step runs the decoder once on the ``(B, W)``
chain ends (a model with ``decode_live_only`` set, the ONNX Runtime back end, on the chains
still alive only: decoding contexts are independent, so their outputs are the same).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F

from multipark.data.chunks import chunk_to_poses
from multipark.geometry.integrate import integrate_chunk
from multipark.plan import Candidate, Path, Segment
from multipark.planner.selection import CandidateSelector


@dataclass(frozen=True)
class BeamConfig:
    """Sizes and penalties of the beam (module docstring)."""

    width: int = 16  # chains kept per scene after each segment
    branch: int = 4  # best valid queries of its gear a chain may continue with
    first_branch: int = 4  # first-segment queries per gear
    unsafe_penalty: float = 1000.0  # [log-prob] for a chain that fails the selector's safety test
    miss_penalty: float = 100.0  # [log-prob] for a stopped chain away from the target (+ its error in m)
    max_step: float = 0.25  # [m] dense integration step of the segments
    max_segments: int | None = 12  # segments per chain; None: the model's N_s (the rollout's limit)

    def __post_init__(self) -> None:
        for name in ("width", "branch", "first_branch", "max_segments"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise ValueError(f"beam.{name} must be at least 1, got {getattr(self, name)}")


class BeamError(ValueError):
    """Beam decoding cannot run with this model and these sizes."""


def supports_beam(model: torch.nn.Module) -> bool:
    """Whether ``model`` decodes segment queries from given starts (MultiPark, GoalStatus, the ablations,
    and their ONNX Runtime back end, :class:`~multipark.export.ort_model.OrtMultiPark`)."""
    from multipark.model.multipark_model import MultiPark

    return isinstance(model, MultiPark) or bool(getattr(model, "segment_queries", False))


@dataclass
class _Chain:
    segments: list[Segment] = field(default_factory=list)  # dense poses, joints exact
    logp: float = 0.0
    safe: bool = True  # every segment passes the selector's first test (CandidateSelector.segments_safe)
    alive: bool = True
    start: np.ndarray = field(default_factory=lambda: np.zeros(3))  # next segment's start, as the rollout integrates it
    miss: float = 0.0  # endpoint error [m] once stopped (CandidateSelector.miss), 0 at the target

    @property
    def end(self) -> np.ndarray:
        return self.segments[-1].poses[-1] if self.segments else np.zeros(3)

    @property
    def gear(self) -> int:
        return self.segments[-1].gear


class BeamDecoder:
    """Beam decoding of a segment-query model (MultiPark and its variants) on a batch of scenes.

    Args:
        model: a :class:`~multipark.model.multipark_model.MultiPark`, whose ``decode(scene, starts)``
            gives ``ds`` ``(B, S, 2, N_q)``, ``kappa`` ``(B, S, 2, N_q, N_p)``, ``score_logits`` and
            ``valid_logits`` ``(B, S, 2, N_q)`` for every start.
        config: beam sizes and penalties.
    """

    def __init__(self, model: torch.nn.Module, config: BeamConfig = BeamConfig()):
        if not supports_beam(model):
            raise BeamError(f"beam decoding needs a segment-query model (MultiPark), not {type(model).__name__}")
        pad = model.config.pad_index
        if config.first_branch > pad or config.branch > pad:
            raise BeamError(f"beam branch and first_branch must be at most {pad} (the queries per gear)")
        self.model = model
        self.config = config

    def _key(self, chain: _Chain, selector: CandidateSelector) -> float:
        k = chain.logp
        if not chain.safe:
            k -= self.config.unsafe_penalty
        if not chain.alive and chain.miss > 0.0:
            k -= self.config.miss_penalty + chain.miss
        return k

    def _extend(self, chain: _Chain, gear: int, ds: float, kappa: np.ndarray, logp: float) -> _Chain:
        """``chain`` grown by one segment; its safety is the parent's until :meth:`_check` tests the segment."""
        poses = chunk_to_poses(chain.end, ds, kappa, gear, max_step=self.config.max_step)
        start = integrate_chunk(chain.start, ds, kappa, gear)[-1]
        return _Chain(chain.segments + [Segment(gear, poses)], chain.logp + logp, chain.safe, True, start)

    @staticmethod
    def _check(grown: list[_Chain], selector: CandidateSelector) -> list[_Chain]:
        """Tests the new last segments of ``grown`` in one batch (an unsafe chain stays unsafe)."""
        todo = [c for c in grown if c.safe]
        tested = selector.segments_safe([c.segments[-1].poses for c in todo], clear=selector.prunes_by_clear)
        for c, ok in zip(todo, tested):
            c.safe = bool(ok)
        return grown

    @torch.no_grad()
    def decode(self, bev: torch.Tensor, target_pose: torch.Tensor, selectors: list[CandidateSelector],
               scene: dict[str, torch.Tensor] | None = None) -> list[list[Candidate]]:
        """Candidates of each scene, ranked by ``selectors[b].rank`` (safe, at the target, score).

        Args:
            bev: ``(B, 3, H, W)`` network input.
            target_pose: ``(B, 3)`` target in the ego frame of each start.
            selectors: one per scene, on that scene's OCC raster.
            scene: the model's encoding of these inputs when the caller has it already (camera
                mode: the selectors test the network's own OCC, so it encodes first).

        Returns:
            Per scene, up to ``width`` candidates (ego frame) best first; ``score`` is the
            softmax of the chains' log-probabilities over the scene's candidates.
        """
        cfg, mcfg = self.config, self.model.config
        pad = mcfg.pad_index
        b = bev.shape[0]
        targets = target_pose.double().cpu().numpy()
        scene = self.model.encode(bev, target_pose) if scene is None else scene
        d = self.model.decode(scene, bev.new_zeros(b, 1, 3))
        logp = F.log_softmax(d["score_logits"][:, 0].double(), dim=-1).cpu().numpy()  # (B, 2, N_q)
        ds, kappa = d["ds"][:, 0].double().cpu().numpy(), d["kappa"][:, 0].double().cpu().numpy()
        beams: list[list[_Chain]] = []
        for i in range(b):
            first = []
            for row, gear in ((0, 1), (1, -1)):
                for q in np.argsort(-logp[i, row, :pad], kind="stable")[: cfg.first_branch]:
                    first.append(self._extend(_Chain(), gear, ds[i, row, q], kappa[i, row, q], logp[i, row, q]))
            beams.append(self._prune(self._check(first, selectors[i]), selectors[i]))
        live_only = bool(getattr(self.model, "decode_live_only", False))  # decode the live chains only
        for _ in range(1, cfg.max_segments or mcfg.n_segments):
            if not any(c.alive for beam in beams for c in beam):
                break
            # the decoder's context of chain k of scene i: k, or with live_only its rank among the live chains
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
            logp = F.log_softmax(d["score_logits"].double(), dim=-1).cpu().numpy()  # (B, W, 2, N_q)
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
                    # the rollout stops on an invalid best query with log(1 - validity), else on padding
                    stop = -float(np.logaddexp(0.0, vl[best])) if best != pad and vl[best] < 0.0 else float(lp[pad])
                    grown.append(_Chain(c.segments, c.logp + stop, c.safe, False, c.start,
                                        selectors[i].miss(c.end, targets[i])))
                    order = [q for q in np.argsort(-lp[:pad], kind="stable") if vl[q] >= 0.0][: cfg.branch]
                    new += [self._extend(c, gear, ds[i, col, row, q], kappa[i, col, row, q], lp[q]) for q in order]
                    grown += new[len(new) - len(order):]
                self._check(new, selectors[i])  # the chains in `grown` are tested in place
                beams[i] = self._prune(grown, selectors[i])
        out = []
        for i, beam in enumerate(beams):
            for c in beam:
                c.alive = False  # the segment budget is spent: chains end where they are
            lp = np.array([c.logp for c in beam])
            score = np.exp(lp - lp.max())
            score /= score.sum()
            cands = [Candidate(float(s), Path(c.segments)) for s, c in zip(score, beam)]
            order, _ = selectors[i].rank(cands, targets[i], passed=[c.safe for c in beam])
            out.append([cands[j] for j in order])
        return out

    def _prune(self, chains: list[_Chain], selector: CandidateSelector) -> list[_Chain]:
        keys = [self._key(c, selector) for c in chains]
        order = sorted(range(len(chains)), key=lambda j: -keys[j])
        return [chains[j] for j in order[: self.config.width]]
