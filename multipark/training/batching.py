"""Length-grouped batches: samples with similar segment counts share a batch, so that little is padded.

Teacher forcing decodes one context per GT segment plus one (:func:`multipark.training.step.trim_segments`),
and a batch decodes as many contexts per sample as its longest sample needs. On the default
dataset (paths of 1-12 segments, 2.8 on average; 2 processes x 8) random batches decode 6.6
contexts per sample where 3.8 are needed; sorting within windows of 10 global batches (the
default config) brings that to 4.2, of 50 to 3.9. The losses of each sample are unchanged; only
which samples share a step changes.

The recipe is the usual bucketing of sequence models (fairseq, ESPnet): a seeded permutation
of the epoch (the same on every rank, as ``DistributedSampler``), cut into windows of
``window`` global batches; each window sorted by length (stable, so ties keep the random
order) and cut into global batches; the global batches shuffled; rank ``r`` of ``W`` takes
every ``W``-th sample of each global batch, so all ranks decode batches of about the same
length and none waits for another at the gradient all-reduce.
"""

from __future__ import annotations

import torch


def length_grouped_batches(lengths: list[int], batch_size: int, world_size: int, rank: int, seed: int,
                           epoch: int, window: int) -> list[list[int]]:
    """This rank's batches of one epoch, grouped by length.

    Args:
        lengths: per dataset index, its length (segments of its GT path).
        batch_size: samples per rank and batch.
        world_size, rank: data-parallel processes and this one's index.
        seed, epoch: the permutation's seed is ``seed + epoch`` (as ``DistributedSampler``).
        window: global batches per sorting window (>= 1).

    Returns:
        ``len(lengths) // (batch_size * world_size)`` batches of ``batch_size`` indices; the
        remainder of the permutation is dropped (``drop_last``).
    """
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    g = torch.Generator().manual_seed(seed + epoch)
    order = torch.randperm(len(lengths), generator=g).tolist()
    gb = batch_size * world_size
    order = order[:len(order) // gb * gb]
    batches = []
    for w in range(0, len(order), gb * window):
        chunk = sorted(order[w:w + gb * window], key=lambda i: lengths[i])  # stable: ties stay random
        batches += [chunk[k:k + gb] for k in range(0, len(chunk), gb)]
    perm = torch.randperm(len(batches), generator=g).tolist()
    return [batches[p][rank::world_size] for p in perm]
