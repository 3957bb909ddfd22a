"""End-to-end shapes, dtypes and ranges of the model and the criterion on a tiny config."""

from __future__ import annotations

import torch

from multipark.model import LossConfig, build_anchors, build_criterion, build_model, build_targets
from tests.test_model_batches import synthetic_batch, tiny_config


def test_forward_shapes_dtypes_and_ranges():
    torch.manual_seed(0)
    cfg = tiny_config()
    b = synthetic_batch(cfg, 3)
    model = build_model(cfg)
    t = build_targets(b, build_anchors(cfg))
    out = model(b["bev"], b["target_pose"], t.starts, rollout_top_k=2, rollout_include=t.first_include)
    ns, npc, nq = cfg.n_segments, cfg.n_pieces, cfg.n_queries
    assert nq == 16 and cfg.pad_index == 15
    assert out["ds"].shape == (3, ns, 2, nq) and out["kappa"].shape == (3, ns, 2, nq, npc)
    assert out["score_logits"].shape == (3, ns, 2, nq) and out["valid_logits"].shape == (3, ns, 2, nq)
    assert out["occ_logits"].shape == (3, 32, 32) and out["psd_logits"].shape == (3, 32, 32)
    assert all(v.dtype == torch.float32 for k, v in out.items() if k != "rollout")
    assert out["ds"].min() >= cfg.ds_min and out["ds"].max() <= cfg.ds_max
    assert out["kappa"].abs().max() <= cfg.kappa_max
    r = out["rollout"]
    k = 4
    assert r["gear"].shape == (3, k, ns) and r["gear"].dtype == torch.int64
    assert r["waypoints"].shape == (3, k, ns, npc + 1, 3) and r["segment_mask"].dtype == torch.bool
    assert r["final_pose"].shape == (3, k, 3) and r["log_score"].shape == (3, k)
    assert r["branch_row"].tolist() == [[0, 0, 1, 1]] * 3
    # the GT winner of the first segment is among the branches of its gear row
    inc = t.first_include
    for i in range(3):
        row = int((inc[i] >= 0).nonzero()[0])
        assert int(inc[i, row]) in r["branch_query"][i, 2 * row:2 * row + 2].tolist()

    crit = build_criterion(LossConfig(), cfg)
    l1, l2 = crit(out, b, t, 1), crit(out, b, t, 2)
    assert set(l1) == {"loss_wpt", "loss_cur", "loss_prob", "loss_val", "loss_occ", "loss_psd"}
    assert set(l2) == set(l1) | {"loss_endpoint", "loss_collision"}
    assert all(v.dim() == 0 and torch.isfinite(v) for v in l2.values())
    assert crit.weights(2)["loss_wpt"] == crit.weight_dict["loss_wpt"] * LossConfig().imitation_weight


def test_semi_anchor_queries_follow_eq4():
    cfg = tiny_config()
    q = build_model(cfg).decoder.queries
    q0 = q()
    assert q0.shape == (2, 16, cfg.d_model)
    # query (lon=1, lat=3) of the backward row, and the forward padding query
    assert torch.allclose(q0[1, 1 * 5 + 3], q.q_lon[1] + q.q_lat[3] + q.q_gear[1])
    assert torch.allclose(q0[0, 15], q.q_pad[0] + q.q_gear[0])


def test_channel_switches_zero_the_inputs():
    torch.manual_seed(0)
    b = synthetic_batch(tiny_config(), 2)
    for switch, ch in (("use_occ", 0), ("use_psd", 1)):
        cfg = tiny_config(**{switch: False})
        model = build_model(cfg).eval()
        t = build_targets(b, build_anchors(cfg))
        noisy = b["bev"].clone()
        noisy[:, ch] = torch.rand_like(noisy[:, ch])
        a = model(b["bev"], b["target_pose"], t.starts)["kappa"]
        c = model(noisy, b["target_pose"], t.starts)["kappa"]
        assert torch.equal(a, c), switch
    # with both switches on, the occupancy channel does change the output
    model = build_model(tiny_config()).eval()
    t = build_targets(b, build_anchors(tiny_config()))
    noisy = b["bev"].clone()
    noisy[:, 0] = torch.rand_like(noisy[:, 0])
    assert not torch.equal(model(b["bev"], b["target_pose"], t.starts)["kappa"],
                           model(noisy, b["target_pose"], t.starts)["kappa"])


def test_outputs_do_not_depend_on_the_batch():
    """GroupNorm, no BatchNorm: a sample's plan is the same alone or in a batch."""
    torch.manual_seed(0)
    cfg = tiny_config()
    b = synthetic_batch(cfg, 3)
    model = build_model(cfg).eval()
    full = model.generate(b["bev"], b["target_pose"], top_k=2)
    one = model.generate(b["bev"][1:2], b["target_pose"][1:2], top_k=2)
    assert torch.allclose(full["waypoints"][1:2], one["waypoints"], atol=1e-5)
