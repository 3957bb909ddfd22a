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
chain ends (a model with ``decode_live_only`` set, MultiPark and its ONNX Runtime back end, on the chains
still alive only: decoding contexts are independent, so their outputs are the same).

The search runs on arrays (:mod:`multipark.planner.beam_chains`): per segment step, all chains
of the batch are stopped, extended, integrated (:func:`~multipark.data.chunks.chunks_to_poses`,
the same numbers as :func:`~multipark.data.chunks.chunk_to_poses` per chain) and ranked at once.
A new segment is tested only where its chain may be kept: a test can only lower a chain's key,
so pruning by the keys as known (an untested chain's its parent's), testing the kept chains
not yet tested (and a few next ones, :data:`TEST_AHEAD`) and pruning again until every kept
chain is tested keeps exactly the chains, in the same order, that testing every new segment
first would keep. The chains pruned untested are never tested.

Bound (``BeamConfig.bound``, on by default): once a scene has a stopped chain that is safe, at
the target and clear (the best a chain can be in the selection's order, short of its score), a
live chain can only be selected over it with a larger log-probability, and a chain's
log-probability only falls as it grows. So after each step the live chains that are unsafe or
whose log-probability is already below that chain's are dropped, and the decoding ends when no
live chain is left. The selected path is the one the full search selects (a dropped chain and
every chain it kept out of the beam rank below the bounding chain at every step, so they never
change what ranks above it); the other candidates are the chains kept when the decoding ended,
and their scores (a softmax over the candidates) are over those. Measured:
``benchmarks/bench_latency.py``.

Retry (``BeamConfig.retry_width`` and after): a scene whose best candidate is not *settled* —
safe, at the target and clear on the raster, as above — is searched again with a wider beam
(``retry_width`` chains, ``retry_branch`` queries, ``retry_segments`` segments), on the same
encoding (with ``retry_unclear`` off, only a scene without a safe path to the target, clear or
not). Of the two searches' best candidates the one first in the selection's order is taken (the
first search's on a tie; with ``retry_takes_unclear`` off, the retry's only when it is clear),
with its search's other candidates. Scenes the first search settles cost no more; tight scenes
get the wider search. The sizes were chosen on a tuning set (seed 3030;
``benchmarks/bench_beam.py``, its output in ``docs/benchmarks/beam.md``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

import numpy as np
import torch
import torch.nn.functional as F

from multipark.data.chunks import chunks_to_poses
from multipark.geometry.integrate import integrate_chunk
from multipark.plan import Candidate, Path
from multipark.planner.beam_chains import Chains, SegmentStore, empty_chains
from multipark.planner.selection import CandidateSelector


@dataclass(frozen=True)
class BeamConfig:
    """Sizes and penalties of the beam (module docstring)."""

    width: int = 8  # chains kept per scene after each segment (the retry widens it where needed)
    branch: int = 4  # best valid queries of its gear a chain may continue with
    first_branch: int = 4  # first-segment queries per gear
    unsafe_penalty: float = 1000.0  # [log-prob] for a chain that fails the selector's safety test
    miss_penalty: float = 100.0  # [log-prob] for a stopped chain away from the target (+ its error in m)
    max_step: float = 0.25  # [m] dense integration step of the segments
    max_segments: int | None = 12  # segments per chain; None: the model's N_s (the rollout's limit)
    bound: bool = True  # drop the live chains that can no longer be selected (module docstring); same selection
    # a second, wider search for the scenes the first leaves unsettled (module docstring, *Retry*); None: none
    retry_width: int | None = 48
    retry_branch: int = 6
    retry_segments: int | None = 16
    retry_unclear: bool = True  # retry a safe path to the target that is not clear as well (else only the others)
    retry_takes_unclear: bool = True  # take the retry's best even when it is not clear (if better); else only clear

    def retry(self) -> BeamConfig | None:
        """The wider search's config, or ``None`` without one."""
        if self.retry_width is None:
            return None
        return replace(self, width=self.retry_width, branch=self.retry_branch, max_segments=self.retry_segments,
                       retry_width=None)

    def __post_init__(self) -> None:
        for name in ("width", "branch", "first_branch", "max_segments", "retry_width", "retry_branch",
                     "retry_segments"):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise ValueError(f"beam.{name} must be at least 1, got {getattr(self, name)}")


class BeamError(ValueError):
    """Beam decoding cannot run with this model and these sizes."""


def supports_beam(model: torch.nn.Module) -> bool:
    """Whether ``model`` decodes segment queries from given starts (MultiPark, GoalStatus, the ablations,
    and their ONNX Runtime back end, :class:`~multipark.export.ort_model.OrtMultiPark`)."""
    from multipark.model.multipark_model import MultiPark

    return isinstance(model, MultiPark) or bool(getattr(model, "segment_queries", False))


TEST_AHEAD = 0.25  # share of the width past it whose untested chains each pruning round tests as well (speed only)


def _scene_rows(scene: dict, rows: list[int], batch: int) -> dict:
    """The scenes ``rows`` of an encoding: every array whose first axis is the batch, indexed; the rest as is."""
    out = {}
    for k, v in scene.items():
        if isinstance(v, torch.Tensor) and v.dim() > 0 and v.shape[0] == batch:
            v = v[torch.as_tensor(rows, dtype=torch.long)]
        elif isinstance(v, np.ndarray) and v.ndim > 0 and v.shape[0] == batch:
            v = v[np.asarray(rows)]
        out[k] = v
    return out


def _numpy(d: dict[str, torch.Tensor], name: str) -> np.ndarray:
    return d[name].double().cpu().numpy()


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
        if config.first_branch > pad or config.branch > pad or (config.retry_width is not None
                                                                 and config.retry_branch > pad):
            raise BeamError(f"beam branch, first_branch and retry_branch must be at most {pad} (the queries per gear)")
        self.model = model
        self.config = config

    def keys(self, chains: Chains) -> np.ndarray:
        """``(B, K)`` the pruning key of each chain, larger first (module docstring)."""
        cfg = self.config
        k = chains.logp - np.where(chains.safe, 0.0, cfg.unsafe_penalty)
        return k - np.where(~chains.alive & (chains.miss > 0.0), cfg.miss_penalty + chains.miss, 0.0)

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
        scene = self.model.encode(bev, target_pose) if scene is None else scene
        out, firsts = self._search(bev, target_pose, selectors, scene)
        wide = self.config.retry()
        if wide is None:
            return out
        settled = (False, False, False, 0.0) if self.config.retry_unclear else (False, False)
        hard = [i for i, k in enumerate(firsts) if k is None or k[:len(settled)] != settled]
        if not hard:
            return out
        index = torch.as_tensor(hard, dtype=torch.long)
        again, keys = BeamDecoder(self.model, wide)._search(bev[index], target_pose[index],
                                                            [selectors[i] for i in hard],
                                                            _scene_rows(scene, hard, bev.shape[0]))
        for i, cands, key in zip(hard, again, keys):
            if key is None or not (self.config.retry_takes_unclear or key[:3] == (False, False, False)):
                continue
            if firsts[i] is None or key < firsts[i]:
                out[i] = cands
        return out

    def _search(self, bev: torch.Tensor, target_pose: torch.Tensor, selectors: list[CandidateSelector],
                scene: dict[str, torch.Tensor]) -> tuple[list[list[Candidate]], list[tuple | None]]:
        """One beam search of :meth:`decode` with this decoder's sizes (no retry): per scene its ranked
        candidates, and the best one's ``(not safe, not at the target, not clear, miss)`` (``None`` without any)."""
        cfg, mcfg = self.config, self.model.config
        b = bev.shape[0]
        steps = cfg.max_segments or mcfg.n_segments
        targets = target_pose.double().cpu().numpy()
        store = SegmentStore()
        d = self.model.decode(scene, bev.new_zeros(b, 1, 3))
        chains = self.prune(self._first(d, store, steps), store, 0, selectors)
        live_only = bool(getattr(self.model, "decode_live_only", False))  # decode the live chains only
        for step in range(1, steps):
            live = chains.used & chains.alive
            if not live.any():
                break
            # the decoder's context of chain k of scene i: k, or with live_only its rank among the live chains
            filled = live if live_only else chains.used
            cols = np.cumsum(filled, axis=1) - 1
            starts = np.zeros((b, int(filled.sum(axis=1).max()), 3))
            rows, ks = np.nonzero(filled)
            starts[rows, cols[rows, ks]] = chains.start[rows, ks]
            d = self.model.decode(scene, torch.as_tensor(starts, dtype=bev.dtype, device=bev.device))
            grown = self._grow(chains, d, cols, store, step, selectors, targets)
            chains = self.prune(grown, store, step, selectors)
            if cfg.bound:
                chains = self.bounded(chains, store, selectors)
        ranked = [self._ranked(chains, i, store, selectors[i], targets[i]) for i in range(b)]
        return [r[0] for r in ranked], [r[1] for r in ranked]

    def _first(self, d: dict[str, torch.Tensor], store: SegmentStore, steps: int) -> Chains:
        """The first segments: each scene's ``first_branch`` best queries of each gear, forward first."""
        cfg = self.config
        pad = self.model.config.pad_index
        logp = F.log_softmax(d["score_logits"][:, 0].double(), dim=-1).cpu().numpy()  # (B, 2, N_q)
        ds, kappa = _numpy(d, "ds")[:, 0], _numpy(d, "kappa")[:, 0]  # (B, 2, N_q), (B, 2, N_q, N_p)
        b = logp.shape[0]
        q = np.argsort(-logp[..., :pad], axis=-1, kind="stable")[..., : cfg.first_branch].reshape(b, -1)
        row = np.broadcast_to(np.repeat([0, 1], cfg.first_branch), q.shape)
        bi = np.broadcast_to(np.arange(b)[:, None], q.shape)
        gear = 1 - 2 * row
        chains = empty_chains(b, q.shape[1], steps)
        zero = np.zeros((q.size, 3))
        seg = self._segments(zero, zero, ds[bi, row, q].ravel(), kappa[bi, row, q].reshape(q.size, -1),
                             gear.ravel(), store)
        chains.used[:] = chains.alive[:] = chains.pending[:] = True
        chains.logp[:] = 0.0 + logp[bi, row, q]
        chains.gear[:] = gear
        chains.start[:], chains.end[:] = seg["start"].reshape(b, -1, 3), seg["end"].reshape(b, -1, 3)
        chains.history[:, :, 0] = seg["index"].reshape(b, -1)
        return chains

    def _segments(self, start: np.ndarray, end: np.ndarray, ds: np.ndarray, kappa: np.ndarray, gear: np.ndarray,
                  store: SegmentStore) -> dict[str, np.ndarray]:
        """``n`` new segments from chain ends ``end`` ``(n, 3)`` (rollout starts ``start``), stored as the next step.

        Returns ``start`` and ``end`` ``(n, 3)`` (the next segment's start as the rollout integrates
        it, the last dense pose) and ``index`` ``(n,)`` (the segments' indices in their step).
        """
        poses, sizes = chunks_to_poses(end, ds, kappa, gear, max_step=self.config.max_step)
        store.add(poses, sizes, gear)
        return {"start": integrate_chunk(start, ds, kappa, gear)[:, -1], "end": poses[np.arange(len(sizes)), sizes - 1],
                "index": np.arange(len(sizes))}

    def _grow(self, chains: Chains, d: dict[str, torch.Tensor], cols: np.ndarray, store: SegmentStore, step: int,
              selectors: Sequence[CandidateSelector], targets: np.ndarray) -> Chains:
        """Every chain of ``chains`` stopped, and continued with its gear's ``branch`` best valid queries.

        Args:
            chains: ``(B, K)`` the beams after the last step.
            d: the decoder's outputs ``(B, W, 2, N_q …)`` at the chains' starts.
            cols: ``(B, K)`` the decoder's context of each chain.

        Returns:
            ``(B, K·(1 + branch))`` chains: chain ``k`` (stopped if it was alive) in slot
            ``k·(1 + branch)``, its continuations after it in query order; safety pending.
        """
        cfg = self.config
        pad = self.model.config.pad_index
        logp = F.log_softmax(d["score_logits"].double(), dim=-1).cpu().numpy()  # (B, W, 2, N_q)
        valid, ds, kappa = _numpy(d, "valid_logits"), _numpy(d, "ds"), _numpy(d, "kappa")
        bi, ki = np.nonzero(chains.used & chains.alive)
        n = len(bi)
        gear = -chains.gear[bi, ki]
        row, col = (gear < 0).astype(np.int64), cols[bi, ki]
        lp, vl = logp[bi, col, row], valid[bi, col, row]  # (n, N_q)
        # the rollout stops on an invalid best query with log(1 - validity), else on padding
        best = lp.argmax(axis=1)
        vb = vl[np.arange(n), best]
        stop = np.where((best != pad) & (vb < 0.0), -np.logaddexp(0.0, vb), lp[:, pad])
        miss = np.zeros(n)
        for i in np.unique(bi):
            miss[bi == i] = selectors[i].misses(chains.end[i, ki[bi == i]], targets[i])
        # continuations: the branch best valid queries, best first
        order = np.argsort(-lp[:, :pad], axis=1, kind="stable")
        ok = np.take_along_axis(vl[:, :pad] >= 0.0, order, axis=1)
        rank = np.cumsum(ok, axis=1) - 1
        ci, qi = np.nonzero(ok & (rank < cfg.branch))
        q, slot = order[ci, qi], rank[ci, qi] + 1
        pb, pk = bi[ci], ki[ci]
        seg = self._segments(chains.start[pb, pk], chains.end[pb, pk], ds[pb, col[ci], row[ci], q],
                             kappa[pb, col[ci], row[ci], q], gear[ci], store)
        # the grown slots
        b, k = chains.shape
        per = 1 + cfg.branch
        grown = empty_chains(b, k * per, chains.history.shape[2])
        for f in fields(Chains):
            getattr(grown, f.name)[:, ::per] = getattr(chains, f.name)
        grown.logp[bi, ki * per] += stop
        grown.alive[bi, ki * per] = False
        grown.miss[bi, ki * per] = miss
        at = pk * per + slot
        grown.used[pb, at] = grown.alive[pb, at] = True
        grown.logp[pb, at] = chains.logp[pb, pk] + lp[ci, q]
        grown.safe[pb, at] = grown.pending[pb, at] = chains.safe[pb, pk]  # an unsafe chain stays unsafe
        grown.gear[pb, at] = gear[ci]
        grown.start[pb, at], grown.end[pb, at] = seg["start"], seg["end"]
        grown.history[pb, at] = chains.history[pb, pk]
        grown.history[pb, at, step] = seg["index"]
        return grown

    def prune(self, grown: Chains, store: SegmentStore, step: int, selectors: Sequence[CandidateSelector]) -> Chains:
        """The ``width`` best chains of each scene, best first, their new segments tested where they are kept.

        Each round tests the untested chains among the best ``width`` by the keys as known (and
        those among the next ``width · TEST_AHEAD``, which saves rounds); the result is the same
        for any look-ahead (module docstring).

        Args:
            grown: ``(B, G)`` chains; ``pending`` ones have an untested last segment of ``step``.
            selectors: per scene, whose first test (:attr:`CandidateSelector.prunes_by_clear`) decides.

        Returns:
            ``(B, min(width, G))`` chains, none pending; a row's unused slots last.
        """
        width = self.config.width
        ahead = width + int(np.ceil(width * TEST_AHEAD))
        rows = np.arange(grown.shape[0])[:, None]
        safe, pending = grown.safe.copy(), grown.pending & grown.used
        while True:
            keys = self.keys(grown.with_(safe=safe))
            order = np.lexsort((-keys, ~grown.used), axis=-1)  # stable: ties keep the slot order
            if not pending[rows, order[:, :width]].any():
                return grown.with_(safe=safe, pending=pending).take(order[:, :width])
            todo = pending[rows, order[:, :ahead]]
            for i in np.flatnonzero(todo.any(axis=1)):
                k = order[i, :ahead][todo[i]]
                sel = selectors[i]
                safe[i, k] = sel.packed_safe(*store.packed(step, grown.history[i, k, step]), clear=sel.prunes_by_clear)
                pending[i, k] = False

    def bounded(self, chains: Chains, store: SegmentStore, selectors: Sequence[CandidateSelector]) -> Chains:
        """``chains`` without the live chains that can no longer be selected (module docstring, *Bound*).

        The bounding chain of a scene is its most probable stopped chain that is safe and at the
        target, if it is clear too (:meth:`CandidateSelector.paths_safe` with ``clear``; with
        ``clear_first`` the pruning test was that one already). Kept chains stay in their order,
        the dropped slots move last.
        """
        done = chains.used & ~chains.alive & chains.safe & (chains.miss == 0.0)
        live = chains.used & chains.alive
        if not (done.any(axis=1) & live.any(axis=1)).any():
            return chains
        drop = np.zeros_like(live)
        for i in np.flatnonzero(done.any(axis=1) & live.any(axis=1)):
            k = int(np.flatnonzero(done[i])[np.argmax(chains.logp[i][done[i]])])
            sel = selectors[i]
            if not sel.prunes_by_clear and not sel.path_safe(Path(store.path_segments(chains.history[i, k])), clear=True):
                continue  # a clear chain may still rank above it
            drop[i] = live[i] & (~chains.safe[i] | (chains.logp[i] < chains.logp[i, k]))
        if not drop.any():
            return chains
        kept = chains.with_(used=chains.used & ~drop, alive=chains.alive & ~drop)
        return kept.take(np.argsort(~kept.used, axis=1, kind="stable"))

    def _ranked(self, chains: Chains, i: int, store: SegmentStore, selector: CandidateSelector,
                target: np.ndarray) -> tuple[list[Candidate], tuple | None]:
        """Scene ``i``'s chains as candidates ranked by ``selector`` (the segment budget is spent, chains end
        here), and the best one's selection key before the score (:meth:`_search`)."""
        n = int(chains.used[i].sum())
        lp = chains.logp[i, :n]
        score = np.exp(lp - lp.max())
        score /= score.sum()
        cands = [Candidate(float(s), Path(store.path_segments(chains.history[i, k]))) for k, s in enumerate(score)]
        if not cands:
            return [], None
        order, reports = selector.rank(cands, target, passed=chains.safe[i, :n])
        r = reports[order[0]]
        key = (not r.safe, not r.reaches, not r.clear,
               float(selector.miss_of(r.long_offset, r.lat_offset, r.yaw_offset, r.reaches)))
        return [cands[j] for j in order], key
