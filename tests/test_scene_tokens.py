"""Scene tokens pooled from feature cells (``token_pool``) and the decoder's cached cross-attention keys / values."""

from __future__ import annotations

import pytest
import torch

from multipark.model import build_anchors, build_model, build_targets
from tests.test_model_batches import synthetic_batch, tiny_config


@pytest.mark.parametrize("pool, grid", [(1, (4, 4)), (2, (2, 2)), (3, (2, 2))])
def test_token_pool_sets_the_token_grid(pool, grid):
    cfg = tiny_config(token_pool=pool)  # 32 x 32 raster, stride 8: 4 x 4 feature cells
    assert cfg.token_grid() == grid and cfg.token_stride == 8 * pool
    b = synthetic_batch(cfg, 2)
    scene = build_model(cfg).eval().encode(b["bev"], b["target_pose"])
    assert scene["memory"].shape == (2, grid[0] * grid[1] + 1, cfg.d_model)
    assert scene["memory_pos"].shape == scene["memory"].shape
    assert scene["occ_logits"].shape == (2, 32, 32)  # the heatmaps keep the feature cells' resolution


def test_a_pooled_token_sits_at_the_centre_of_its_cells():
    fine = build_model(tiny_config()).encoder.cell_centres(4, 4, torch.zeros(1))
    coarse = build_model(tiny_config(token_pool=2)).encoder.cell_centres(2, 2, torch.zeros(1))
    blocks = fine.view(2, 2, 2, 2, 2).permute(0, 2, 1, 3, 4).reshape(4, 4, 2)  # (token, its 4 cells, xy)
    assert torch.allclose(coarse, blocks.mean(1))


def test_token_pool_below_one_is_refused():
    with pytest.raises(ValueError, match="token_pool"):
        tiny_config(token_pool=0)


def _without_cache(scene: dict) -> dict:
    return {k: v for k, v in scene.items() if k not in ("cross_k", "cross_v")}


@pytest.mark.parametrize("pool", [1, 2])
def test_cached_keys_and_values_decode_as_the_uncached_ones(pool):
    torch.manual_seed(0)
    cfg = tiny_config(token_pool=pool)
    model = build_model(cfg).eval()
    b = synthetic_batch(cfg, 3)
    scene = model.encode(b["bev"], b["target_pose"])
    assert scene["cross_k"].shape == (3, cfg.n_dec_layers, cfg.n_heads, scene["memory"].shape[1],
                                      cfg.d_model // cfg.n_heads)
    starts = torch.randn(3, 5, 3)
    with torch.no_grad():
        cached, plain = model.decode(scene, starts), model.decode(_without_cache(scene), starts)
        for k in ("ds", "kappa", "score_logits", "valid_logits"):
            assert torch.allclose(cached[k], plain[k], atol=1e-6), k
        ra, rb = model.rollout(scene, top_k=3), model.rollout(_without_cache(scene), top_k=3)
    for k in ("waypoints", "log_score", "num_segments"):
        assert torch.allclose(ra[k].float(), rb[k].float(), atol=1e-5), k


def test_cached_keys_and_values_give_the_same_gradients():
    torch.manual_seed(1)
    cfg = tiny_config(token_pool=2)
    model = build_model(cfg).train()
    b = synthetic_batch(cfg, 2)
    t = build_targets(b, build_anchors(cfg))
    grads = []
    for strip in (False, True):
        model.zero_grad()
        scene = model.encode(b["bev"], b["target_pose"])
        scene = _without_cache(scene) if strip else scene
        out = model.decode(scene, t.starts)
        r = model.rollout(scene, top_k=2, include=t.first_include)
        (out["kappa"].sum() + out["score_logits"].sum() + r["waypoints"].sum()).backward()
        grads.append({n: p.grad.clone() for n, p in model.named_parameters() if p.grad is not None})
    assert grads[0].keys() == grads[1].keys()
    for n in grads[0]:
        assert torch.allclose(grads[0][n], grads[1][n], atol=1e-5, rtol=1e-4), n
