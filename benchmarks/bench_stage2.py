"""Stage-2 (argmax finetuning) step time from trained weights: the pruned collision loss and live-chain rollout against the dense ones.

``bench_train.py`` measures stage 2 right after a few hundred stage-1 steps, where no chain has
learnt to stop and every rollout decodes all ``N_s`` segments. Real argmax finetuning starts from
a trained stage-1 model (the shipped weights are the default config's stage-1 model). This
script times full stage-2 optimizer steps (forward, rollout, losses, backward, AdamW) from such
weights on batches of the real training data, for two option sets of the same code:

- ``dense``: the EC-ESDF collision loss over every pose-point pair (``EgoESDF.at_poses``, what
  the criterion computed before ``EgoESDF.pair_sum_sq``) and a rollout that decodes every chain of
  every scene at every segment (the rollout before ``MultiPark._decode_alive`` left stopped ones out);
- ``pruned``: the code as it is (both exact: ``tests/test_model_esdf.py``, ``tests/test_model_rollout.py``).

Both variants take the same batches (length-grouped as the default config groups them), the same
weights and the same RNG seeds, alternating over ``--rounds`` so that machine drift hits both; one
process, ``--threads`` torch threads, the per-process batch of the default config.

    python benchmarks/bench_stage2.py --weights multipark/assets/multipark_default.pt --data runs/data/train \\
        --out docs/benchmarks/stage2.md
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from machine import cpu_name  # noqa: E402

from multipark.allocator import keep_freed_memory  # noqa: E402
from multipark.data.features import bev_config_of  # noqa: E402
from multipark.dataset.torch_dataset import ShardDataset  # noqa: E402
from multipark.model import build_anchors, build_criterion, build_model  # noqa: E402
from multipark.model.ec_esdf import EgoESDF  # noqa: E402
from multipark.model.multipark_model import MultiPark  # noqa: E402
from multipark.training.batching import length_grouped_batches  # noqa: E402
from multipark.training.collate import collate  # noqa: E402
from multipark.training.config import load_config  # noqa: E402
from multipark.training.perception_noise import PerceptionNoise  # noqa: E402
from multipark.training.step import train_step  # noqa: E402
from multipark.training.train_loop import make_optimizer  # noqa: E402


def dense_pair_sum_sq(self, poses, points, point_mask, pose_weight):
    """The dense evaluation ``pair_sum_sq`` replaces (same value and gradient)."""
    return ((self.at_poses(poses, points, point_mask) ** 2).sum(-1) * pose_weight).sum(-1)


def decode_every_chain(self, scene, start, rows, alive):
    """The rollout's decoding before live chains were singled out: every chain, every scene."""
    return PRUNED_DECODE(self, scene, start, rows, torch.ones_like(alive))


PRUNED_SUM, PRUNED_DECODE = EgoESDF.pair_sum_sq, MultiPark._decode_alive


def use(variant: str) -> None:
    dense = variant == "dense"
    EgoESDF.pair_sum_sq = dense_pair_sum_sq if dense else PRUNED_SUM
    MultiPark._decode_alive = decode_every_chain if dense else PRUNED_DECODE


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--weights", required=True, help="trained stage-1 checkpoint (training checkpoint or weights)")
    ap.add_argument("--data", default="runs/data/train", help="training data folder (default: runs/data/train)")
    ap.add_argument("--config", default="multipark_cpu", help="training config (default: multipark_cpu)")
    ap.add_argument("--steps", type=int, default=10, help="timed steps per variant and round (default: 10)")
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds (default: 3)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default: 1, as each training process)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", help="also write the Markdown report here")
    args = ap.parse_args()
    keep_freed_memory()  # the allocator as `multipark train` sets it
    torch.set_num_threads(args.threads)
    cfg = load_config(args.config)
    m = cfg.model
    ds = ShardDataset(args.data, kinds=cfg.data.kinds, bev=bev_config_of(m), max_segments=m.n_segments,
                      pieces=m.n_pieces, max_points=cfg.data.max_points)
    bs = cfg.batch_size
    index = length_grouped_batches(ds.segment_counts(), bs, 1, 0, args.seed, 0, max(cfg.length_grouping, 1))
    need = 2 + args.steps * args.rounds
    batches = [collate([ds[i] for i in b]) for b in index[:need]]
    state = torch.load(args.weights, map_location="cpu", weights_only=False)
    weights = state.get("model", state)
    criterion, anchors = build_criterion(cfg.loss, m, cfg.get_vehicle()), build_anchors(m)
    noise = PerceptionNoise(cfg.noise)
    times: dict[str, list[float]] = {"dense": [], "pruned": []}
    losses: dict[str, list[float]] = {"dense": [], "pruned": []}
    for r in range(args.rounds):
        chunk = batches[2 + r * args.steps: 2 + (r + 1) * args.steps]
        for variant in ("dense", "pruned") if r % 2 == 0 else ("pruned", "dense"):
            use(variant)
            torch.manual_seed(args.seed + r)
            model = build_model(m)
            model.load_state_dict(weights)
            model.train()
            opt = make_optimizer(model, cfg)
            gen = torch.Generator().manual_seed(args.seed + r)
            for b in batches[:2]:  # warm-up
                train_step(model, criterion, anchors, opt, noise(b, gen), 2, cfg.grad_clip)
            for b in chunk:
                t0 = time.perf_counter()
                terms = train_step(model, criterion, anchors, opt, noise(b, gen), 2, cfg.grad_clip)
                times[variant].append(time.perf_counter() - t0)
                losses[variant].append(terms["loss"])
            print(f"round {r} {variant}: {statistics.mean(times[variant][-len(chunk):]) * 1000:.0f} ms/step",
                  flush=True)
    use("pruned")
    d, p = (statistics.mean(times[k]) for k in ("dense", "pruned"))
    gap = max(abs(a - b) for a, b in zip(losses["dense"], losses["pruned"]))
    lines = ["# Stage-2 step time from trained weights", "",
             "Command: `python benchmarks/bench_stage2.py " + " ".join(sys.argv[1:]) + "`", "",
             f"- Machine: {cpu_name()}, {args.threads} torch thread(s), Python {platform.python_version()}, "
             f"torch {torch.__version__}.",
             f"- Weights: `{args.weights}`; data: `{args.data}` ({len(ds)} samples), config `{args.config}`, "
             f"batch {bs} (one process of the default two), {args.steps} timed steps per variant in each of "
             f"{args.rounds} alternating rounds, seed {args.seed}.",
             "- Variants (module docstring): `dense` computes the collision loss over every pose-point pair and "
             "decodes every chain; `pruned` is the code as it is.", "",
             "| variant | ms per stage-2 step | samples/s | × |", "|---|---:|---:|---:|",
             f"| dense | {d * 1000:.0f} | {bs / d:.1f} | 1.00 |",
             f"| pruned | {p * 1000:.0f} | {bs / p:.1f} | {d / p:.2f} |", "",
             f"Largest difference of the step losses between the variants (same batches, weights and seeds, "
             f"round by round): {gap:.2e}. Not an exactness check: once a chain stops, the pruned rollout "
             "decodes fewer contexts and so draws other dropout masks; the exactness of both changes is "
             "tested with dropout off (`tests/test_model_esdf.py`, `tests/test_model_rollout.py`)."]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        Path(args.out).write_text(text)


if __name__ == "__main__":
    main()
