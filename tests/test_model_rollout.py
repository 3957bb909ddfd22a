"""The next-segment AR rollout: alternating gears, joined segments, stopping, candidates."""

from __future__ import annotations

import numpy as np
import torch

from multipark.geometry import wrap_angle
from multipark.model import build_model, rollout_paths
from tests.test_model_batches import synthetic_batch, tiny_config


def _model(valid_bias: float, seed: int = 0):
    torch.manual_seed(seed)
    model = build_model(tiny_config(n_segments=5)).eval()
    model.decoder.valid_head.mlp[-1].bias.data.fill_(valid_bias)  # force "valid" (or "invalid") everywhere
    return model


def test_rollout_gears_alternate_and_segments_join():
    model = _model(10.0)
    b = synthetic_batch(model.config, 4)
    out = model.generate(b["bev"], b["target_pose"], top_k=3)
    gear, wp, mask = out["gear"], out["waypoints"], out["segment_mask"]
    assert gear.shape == (4, 6, 5)
    n = out["num_segments"]
    assert (n >= 1).all() and (n <= 5).all() and (n > 1).any()
    for i in range(4):
        for k in range(6):
            m = int(n[i, k])
            g = gear[i, k]
            assert torch.all(g[:m] != 0) and torch.all(g[m:] == 0) and mask[i, k, :m].all()
            assert torch.all(g[1:m] * g[:m - 1] == -1)  # alternating gears
            assert torch.allclose(wp[i, k, 0, 0], torch.zeros(3))  # starts at the ego pose
            for j in range(1, m):
                assert torch.equal(wp[i, k, j, 0], wp[i, k, j - 1, -1])  # joined
            end = wp[i, k, m - 1, -1]
            assert torch.allclose(out["final_pose"][i, k, :2], end[:2])
            assert abs(float(wrap_angle(float(out["final_pose"][i, k, 2] - end[2])))) < 1e-5
    # candidates best first, scores a distribution, first segments distinct, both gears used
    assert torch.all(out["log_score"][:, :-1] >= out["log_score"][:, 1:])
    assert torch.allclose(out["score"].sum(-1), torch.ones(4))
    first = set(zip(out["branch_row"][0].tolist(), out["branch_query"][0].tolist()))
    assert len(first) == 6 and {r for r, _ in first} == {0, 1}
    assert set(gear[:, :, 0].flatten().tolist()) == {1, -1}


def test_rollout_stops_on_invalid_and_keeps_the_first_segment():
    model = _model(-10.0)
    b = synthetic_batch(model.config, 3)
    out = model.generate(b["bev"], b["target_pose"], top_k=1)
    assert out["num_segments"].tolist() == [[1, 1]] * 3
    assert sorted(out["gear"][0, :, 0].tolist()) == [-1, 1]  # one forward-first and one backward-first chain
    # segments after the stop collapse onto the final pose
    later = out["waypoints"][:, :, 1:]
    assert torch.allclose(later, out["waypoints"][:, :, :1, -1:].expand_as(later))


def test_rollout_paths_are_plan_candidates():
    model = _model(10.0)
    b = synthetic_batch(model.config, 2)
    out = model.generate(b["bev"], b["target_pose"], top_k=2)
    cands = rollout_paths(out, 1)
    assert len(cands) == 4
    assert [c.score for c in cands] == sorted((c.score for c in cands), reverse=True)
    for k, c in enumerate(cands):
        segs = c.path.segments
        assert len(segs) == int(out["num_segments"][1, k])
        np.testing.assert_allclose(segs[0].poses[0], 0.0, atol=1e-12)
        for a, s in zip(segs[:-1], segs[1:]):
            assert a.gear == -s.gear
            np.testing.assert_array_equal(a.poses[-1], s.poses[0])
        steps = np.concatenate([np.linalg.norm(np.diff(s.poses[:, :2], axis=0), axis=1) for s in segs])
        assert steps.max() <= 0.25 + 1e-9
        np.testing.assert_allclose(c.path.final_pose()[:2], out["final_pose"][1, k, :2].numpy(), atol=2e-2)


def test_generate_is_batched_and_deterministic():
    model = _model(10.0)
    b = synthetic_batch(model.config, 3)
    a = model.generate(b["bev"], b["target_pose"], top_k=2)
    c = model.generate(b["bev"], b["target_pose"], top_k=2)
    assert all(torch.equal(a[k], c[k]) for k in a)
    assert not torch.is_grad_enabled() or not a["waypoints"].requires_grad


def test_rollout_decodes_only_live_chains_with_the_same_result_and_gradient():
    """Stopped chains and scenes are left out of the decoding; the rollout and its gradient are unchanged."""
    from multipark.model.multipark_model import MultiPark

    torch.manual_seed(3)
    model = build_model(tiny_config(n_segments=5)).train()
    model.decoder.valid_head.mlp[-1].bias.data.fill_(0.5)  # some scenes' chains stop early, others run on
    model.decoder.valid_head.mlp[-1].weight.data.normal_(0.0, 3.0)
    for m in model.modules():
        if isinstance(m, torch.nn.Dropout):
            m.p = 0.0
    b = synthetic_batch(model.config, 5)
    calls = []

    def full(scene, start, rows, alive):  # the reference: decode every chain every time
        calls.append(int(alive.sum()))
        return MultiPark._decode_alive(model, scene, start, rows, torch.ones_like(alive))

    dropped = []

    def spy(scene, start, rows, alive):  # the code under test, noting when whole scenes were left out
        dropped.append(bool((~alive.any(1)).any()))
        return MultiPark._decode_alive(model, scene, start, rows, alive)

    results = []
    for patched in (False, True):
        model.zero_grad()
        model._decode_alive = full if patched else spy
        scene = model.encode(b["bev"], b["target_pose"])
        out = model.rollout(scene, top_k=2)
        (out["final_pose"].sum() + out["log_score"].sum() + out["waypoints"].sum()).backward()
        grads = torch.cat([p.grad.flatten() for p in model.parameters() if p.grad is not None])
        results.append((out, grads))
        del model._decode_alive
    (a, ga), (r, gr) = results
    assert min(calls) < 20 and any(dropped)  # chains stopped and whole scenes were left out
    for key in ("gear", "segment_mask", "num_segments"):
        assert torch.equal(a[key], r[key]), key
    for key in ("ds", "kappa", "waypoints", "final_pose", "log_score"):
        assert torch.allclose(a[key], r[key], atol=1e-5), key
    assert torch.allclose(ga, gr, atol=1e-5)


def test_the_live_chain_picks_are_the_per_context_picks():
    """What the rollout takes from `_decode_alive` (gear row, then query) is `_pick` of the decoder output."""
    from multipark.model.multipark_model import MultiPark, _pick

    torch.manual_seed(4)
    model = build_model(tiny_config(n_segments=3)).eval()
    b = synthetic_batch(model.config, 3)
    with torch.no_grad():
        scene = model.encode(b["bev"], b["target_pose"])
        start = torch.randn(3, 4, 3) * 0.5
        rows = torch.randint(0, 2, (3, 4))
        q = torch.randint(0, model.config.n_queries, (3, 4))
        d = model.decode(scene, start)
        for alive in (torch.ones(3, 4, dtype=torch.bool), torch.tensor([[1, 0, 1, 0], [0, 0, 0, 0], [0, 1, 1, 1]]) > 0):
            logp, valid, ds, kappa = MultiPark._decode_alive(model, scene, start, rows, alive)
            live = alive
            assert torch.allclose(valid.gather(-1, q[..., None])[..., 0][live], _pick(d["valid_logits"], rows, q)[live],
                                  atol=1e-5)
            assert torch.allclose(ds.gather(-1, q[..., None])[..., 0][live], _pick(d["ds"], rows, q)[live], atol=1e-5)
            bi = torch.arange(3)[:, None].expand(3, 4)
            ki = torch.arange(4)[None, :].expand(3, 4)
            assert torch.allclose(kappa[bi, ki, q][live], _pick(d["kappa"], rows, q)[live], atol=1e-5)
            full = torch.log_softmax(d["score_logits"], dim=-1)
            assert torch.allclose(logp.gather(-1, q[..., None])[..., 0][live], _pick(full, rows, q)[live], atol=1e-5)
