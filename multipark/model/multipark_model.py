"""MultiPark: scene encoder + segment decoder, with the next-segment AR rollout on the model.

``forward`` decodes given segment starts in parallel (teacher forcing, paper Eq. 7) and, for
argmax finetuning (Eq. 8), also runs the differentiable on-policy rollout. ``generate`` is the
inference rollout under ``torch.no_grad()``.

Rollout (paper, end of §Query-Based Multimodal Decoding): from the start ``s_0 = [0, 0, 0]``
both gear rows are decoded; a chain starts from each of the ``top_k`` best non-padding
queries of each gear (``top_k = 1``: the paper's forward-first and backward-first chains;
larger ``top_k`` branches the first segment for multimodal alternatives). Every later step
decodes from the chain's current end pose and takes the argmax query of the *other* gear, so
gears alternate and each segment starts where the previous one ended. A chain stops when the
padding query wins or the chosen query's validity is below 0.5, or after ``N_s`` segments;
the first segment is always kept, so every candidate has at least one segment. A chain's
score is its log-probability under the AR factorisation (paper Eq. 2): the sum of the chosen
queries' log-softmax scores plus the log-probability of the stop (the padding score, or
``log(1 - validity)``).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from multipark.geometry.integrate import integrate_chunk_torch
from multipark.model.config import ModelConfig
from multipark.model.decoder import SegmentDecoder
from multipark.model.pose_ops import wrap
from multipark.model.queries import gear_row, row_gear
from multipark.model.scene_encoder import SceneEncoder, perception_outputs


def _pick(t: Tensor, rows: Tensor, queries: Tensor) -> Tensor:
    """Select one query per context.

    Args:
        t: ``(B, S, 2, N_q, ...)`` with ``S == K`` or ``S == 1`` (broadcast to all K).
        rows, queries: ``(B, K)`` gear row and query index.

    Returns:
        ``(B, K, ...)``.
    """
    b, k = rows.shape
    bi = torch.arange(b, device=rows.device)[:, None].expand(b, k)
    si = torch.arange(k, device=rows.device)[None, :].expand(b, k) if t.shape[1] == k else torch.zeros_like(rows)
    return t[bi, si, rows, queries]


class MultiPark(nn.Module):
    """The MultiPark planner network (see the module docstring)."""

    # decoding contexts are independent (self-attention within a context, cross-attention per query),
    # so a caller may decode only the chains still alive (BeamDecoder.decode): same outputs, fewer starts
    decode_live_only = True

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        self.encoder = SceneEncoder(config)
        self.decoder = SegmentDecoder(config)

    # ------------------------------------------------------------------ building blocks
    def encode(self, bev: Tensor, target_pose: Tensor, images: Tensor | None = None) -> dict[str, Tensor]:
        """``(B, 3, H, W)`` rasters and ``(B, 3)`` target pose (camera mode: and ``(B, C, 3, H_img, W_img)``
        images) -> scene dict (see :class:`SceneEncoder`), with every decoder layer's cross-attention keys
        and values of the scene tokens (:meth:`SegmentDecoder.with_cross_kv`), projected once for all
        the decodes of the scene (the rollout's segments, the beam's steps)."""
        return self.decoder.with_cross_kv(self.encoder(bev, target_pose, images))

    def decode(self, scene: dict[str, Tensor], starts: Tensor) -> dict[str, Tensor]:
        """``(B, S, 3)`` start poses -> per-query chunks, scores, validity (see :class:`SegmentDecoder`)."""
        return self.decoder(scene, starts)

    def forward(self, bev: Tensor, target_pose: Tensor, starts: Tensor, rollout_top_k: int = 0,
                rollout_include: Tensor | None = None, images: Tensor | None = None) -> dict[str, Tensor]:
        """Teacher-forced decoding of given starts, plus the on-policy rollout when asked.

        Args:
            bev: ``(B, 3, H, W)`` rasters [occ, psd, target].
            target_pose: ``(B, 3)``.
            starts: ``(B, S, 3)`` segment starts to decode in parallel (the GT starts in training).
            rollout_top_k: if > 0, also run the differentiable rollout with this many first-segment
                branches per gear (:meth:`rollout`), returned under ``"rollout"``.
            rollout_include: ``(B, 2)`` first-segment query per gear row that must start a branch
                (``-1``: none), e.g. the GT-matched winner.
            images: camera mode only: ``(B, C, 3, H_img, W_img)`` camera images.

        Returns:
            ``ds`` ``(B, S, 2, N_q)``, ``kappa`` ``(B, S, 2, N_q, N_p)``, ``score_logits`` and
            ``valid_logits`` ``(B, S, 2, N_q)``, ``occ_logits`` and ``psd_logits`` ``(B, H, W)``,
            and ``rollout`` (a dict, see :meth:`rollout`) when ``rollout_top_k > 0``.
        """
        scene = self.encode(bev, target_pose, images)
        out = self.decode(scene, starts)
        out.update(perception_outputs(scene))
        if rollout_top_k > 0:
            out["rollout"] = self.rollout(scene, rollout_top_k, rollout_include)
        return out

    # ------------------------------------------------------------------ rollout
    def first_queries(self, logp: Tensor, top_k: int, include: Tensor | None = None) -> Tensor:
        """The first-segment branches: the ``top_k`` best non-padding queries of each gear row.

        Args:
            logp: ``(B, 2, N_q)`` log-probabilities at the start.
            include: ``(B, 2)`` query that must be among a row's branches (replacing its
                ``top_k``-th), ``-1`` for none.

        Returns:
            ``(B, 2, top_k)`` query indices.
        """
        pad = self.config.pad_index
        if not 1 <= top_k <= pad:
            raise ValueError(f"top_k must be in [1, {pad}], got {top_k}")
        top = logp[..., :pad].topk(top_k, dim=-1).indices
        if include is not None:
            present = (top == include.unsqueeze(-1)).any(-1)
            last = torch.where(~present & (include >= 0), include, top[..., -1])
            top = torch.cat([top[..., :-1], last.unsqueeze(-1)], dim=-1)
        return top

    def rollout(self, scene: dict[str, Tensor], top_k: int = 1, include: Tensor | None = None) -> dict[str, Tensor]:
        """Next-segment AR rollout of ``K = 2 * top_k`` chains per scene (differentiable).

        Gradients flow through the chosen chunks and the RK2 integration (also into later
        segments' start poses); the choices themselves are argmax. Chains are in branch
        order: forward-first branches, then backward-first, each by decreasing first score.

        Args:
            scene: output of :meth:`encode`.
            top_k: first-segment branches per gear.
            include: see :meth:`first_queries`.

        Returns:
            ``gear`` ``(B, K, N_s)`` int64 (+1/-1, 0 after the chain stopped), ``ds`` ``(B, K, N_s)``,
            ``kappa`` ``(B, K, N_s, N_p)``, ``waypoints`` ``(B, K, N_s, N_p + 1, 3)`` (segments after
            the stop collapse onto the final pose), ``segment_mask`` ``(B, K, N_s)`` bool,
            ``num_segments`` ``(B, K)``, ``final_pose`` ``(B, K, 3)`` (yaw continuous), ``log_score``
            ``(B, K)``, ``branch_row`` / ``branch_query`` ``(B, K)`` the first segment's gear row and query.
        """
        cfg = self.config
        memory = scene["memory"]
        b = memory.shape[0]
        pad = cfg.pad_index
        d0 = self.decode(scene, memory.new_zeros(b, 1, 3))
        logp0 = F.log_softmax(d0["score_logits"][:, 0], dim=-1)  # (B, 2, N_q)
        first = self.first_queries(logp0, top_k, include)  # (B, 2, k)
        rows = torch.arange(2, device=memory.device).view(1, 2, 1).expand_as(first).reshape(b, -1)
        queries = first.reshape(b, -1)
        k = rows.shape[1]
        gear = row_gear(rows).to(memory.dtype)
        start = memory.new_zeros(b, k, 3)
        ds, kappa = _pick(d0["ds"], rows, queries), _pick(d0["kappa"], rows, queries)
        bi = torch.arange(b, device=memory.device)[:, None].expand(b, k)
        ki = torch.arange(k, device=memory.device)[None, :].expand(b, k)
        log_score = logp0[bi, rows, queries]
        alive = torch.ones(b, k, dtype=torch.bool, device=memory.device)
        rec: dict[str, list[Tensor]] = {"gear": [], "ds": [], "kappa": [], "waypoints": [], "segment_mask": []}
        for j in range(cfg.n_segments):
            if j > 0:
                seg_rows = gear_row(gear)
                logp, valid_all, ds_all, kappa_all = self._decode_alive(scene, start, seg_rows, alive)
                q = logp.argmax(-1)
                valid_logit = valid_all.gather(-1, q.unsqueeze(-1)).squeeze(-1)
                is_pad = q == pad
                stop = alive & (is_pad | (valid_logit < 0.0))
                stop_logp = torch.where(is_pad, logp[..., pad], F.logsigmoid(-valid_logit))
                go = alive & ~stop
                chosen_logp = logp.gather(-1, q.unsqueeze(-1)).squeeze(-1)
                log_score = log_score + torch.where(stop, stop_logp, torch.zeros_like(stop_logp)) \
                    + torch.where(go, chosen_logp, torch.zeros_like(chosen_logp))
                ds = ds_all.gather(-1, q.unsqueeze(-1)).squeeze(-1)
                kappa = kappa_all[bi, ki, q]
                alive = go
            wp = integrate_chunk_torch(start, ds, kappa, gear)  # (B, K, N_p + 1, 3)
            keep = alive[..., None, None]
            wp = torch.where(keep, wp, start.unsqueeze(-2).expand_as(wp))
            rec["waypoints"].append(wp)
            rec["ds"].append(torch.where(alive, ds, torch.zeros_like(ds)))
            rec["kappa"].append(torch.where(alive[..., None], kappa, torch.zeros_like(kappa)))
            rec["gear"].append(torch.where(alive, gear, torch.zeros_like(gear)).long())
            rec["segment_mask"].append(alive)
            start = wp[..., -1, :]
            gear = -gear
            if j + 1 < cfg.n_segments and not bool(alive.any()):
                # every chain has stopped: the remaining segments are empty
                for _ in range(j + 1, cfg.n_segments):
                    rec["waypoints"].append(start.unsqueeze(-2).expand_as(wp))
                    rec["ds"].append(torch.zeros_like(ds))
                    rec["kappa"].append(torch.zeros_like(kappa))
                    rec["gear"].append(torch.zeros_like(rec["gear"][-1]))
                    rec["segment_mask"].append(torch.zeros_like(alive))
                break
        out = {name: torch.stack(v, dim=2) for name, v in rec.items()}
        out["num_segments"] = out["segment_mask"].sum(-1)
        out["final_pose"] = start
        out["log_score"] = log_score
        out["branch_row"], out["branch_query"] = rows, queries
        return out

    def _decode_alive(self, scene: dict[str, Tensor], start: Tensor, rows: Tensor,
                      alive: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Decode the chains' next segment in their gear row, only for the scenes and chains still alive.

        Scenes without a live chain are left out and each remaining scene decodes as many
        contexts as its most alive-chained neighbour needs (its live chains first), so a
        rollout whose chains stop early stops paying for them. Contexts are independent in the
        decoder (self-attention within a context, cross-attention per query), so the live
        chains' outputs are those of decoding all of them; the others are returned as zeros
        (the rollout masks them).

        Args:
            start: ``(B, K, 3)``; rows: ``(B, K)`` gear row of each chain's segment; alive: ``(B, K)`` bool.

        Returns:
            ``logp`` ``(B, K, N_q)`` log-softmax scores, ``valid_logits`` and ``ds`` ``(B, K, N_q)``,
            ``kappa`` ``(B, K, N_q, N_p)``.
        """
        b, k = alive.shape
        if bool(alive.all()):
            d = self.decode(scene, start)
            bi = torch.arange(b, device=start.device)[:, None].expand(b, k)
            ki = torch.arange(k, device=start.device)[None, :].expand(b, k)
            return (F.log_softmax(d["score_logits"][bi, ki, rows], dim=-1), d["valid_logits"][bi, ki, rows],
                    d["ds"][bi, ki, rows], d["kappa"][bi, ki, rows])
        sb = alive.any(1).nonzero().squeeze(1)  # (B',) scenes with a live chain
        n = max(int(alive.sum(1).max()), 1)
        order = torch.argsort((~alive[sb]).to(torch.int8), dim=1, stable=True)[:, :n]  # (B', n) live chains first
        sub = {key: v[sb] for key, v in scene.items() if isinstance(v, Tensor) and v.shape[:1] == (b,)}
        bs = sb[:, None].expand_as(order)
        d = self.decode(sub, start[bs, order])
        bj = torch.arange(len(sb), device=start.device)[:, None].expand_as(order)
        kj = torch.arange(n, device=start.device)[None, :].expand_as(order)
        r = rows[bs, order]
        nq, npc = d["ds"].shape[-1], d["kappa"].shape[-1]
        logp_live = F.log_softmax(d["score_logits"][bj, kj, r], dim=-1)
        logp = logp_live.new_zeros(b, k, nq).index_put((bs, order), logp_live)
        valid = d["valid_logits"].new_zeros(b, k, nq).index_put((bs, order), d["valid_logits"][bj, kj, r])
        ds = d["ds"].new_zeros(b, k, nq).index_put((bs, order), d["ds"][bj, kj, r])
        kappa = d["kappa"].new_zeros(b, k, nq, npc).index_put((bs, order), d["kappa"][bj, kj, r])
        return logp, valid, ds, kappa

    @torch.no_grad()
    def generate(self, bev: Tensor, target_pose: Tensor, top_k: int = 1, images: Tensor | None = None,
                 scene: dict[str, Tensor] | None = None) -> dict[str, Tensor]:
        """Plan: candidate paths for a batch of scenes, best first.

        Call ``model.eval()`` first (dropout). ``K = 2 * top_k`` candidates per scene.

        Args:
            bev: ``(B, 3, H, W)``.
            target_pose: ``(B, 3)``.
            top_k: first-segment branches per gear (1 gives the two chains of the paper).
            images: camera mode only: ``(B, C, 3, H_img, W_img)`` camera images.
            scene: the :meth:`encode` output of these inputs, when the caller has it already.

        Returns:
            The :meth:`rollout` dict sorted by decreasing ``log_score`` along ``K``, with
            ``final_pose`` yaw wrapped to ``[-pi, pi)`` and ``score`` ``(B, K)``, the candidates'
            softmax-normalised probabilities.
        """
        out = self.rollout(self.encode(bev, target_pose, images) if scene is None else scene, top_k)
        order = out["log_score"].argsort(dim=-1, descending=True)
        for name, v in out.items():
            idx = order.view(order.shape + (1,) * (v.dim() - 2)).expand_as(v)
            out[name] = v.gather(1, idx)
        out["final_pose"] = torch.cat([out["final_pose"][..., :2], wrap(out["final_pose"][..., 2:])], dim=-1)
        out["score"] = torch.softmax(out["log_score"], dim=-1)
        return out
