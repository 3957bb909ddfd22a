"""Stage 2 on the multi-move samples only (``TrainConfig.stage2_min_segments``).

Argmax finetuning (paper Eq. 8) rolls the model out on its own predictions and corrects where the
rollout ends and what it hits. On a one- or two-segment sample a greedy rollout is already close
to the expert's path; the compounding errors that stage 2 exists for are on the long paths: the
K-turns and parallel-slot manoeuvres of the complex and extreme scenes. With
``stage2_min_segments: N`` stage 2 draws its batches from the training samples whose expert path
(from the sample's start) has at least ``N`` gear segments, and stage 1 is unchanged.

The paper trains stage 2 on its whole dataset; which samples the second stage sees is not stated
there, and this restriction is a choice of the recipe, off (0) unless a config names it.

Determinism: the stage-2 sample order is a function of the config and the stage-2 step alone (a
seeded permutation per pass over the subset, as in stage 1), so a resumed run takes the same
batches as one that was never stopped.
"""

from __future__ import annotations

from torch.utils.data import Dataset


class SegmentSubset(Dataset):
    """The samples of ``dataset`` whose GT path has at least ``min_segments`` segments.

    ``dataset`` must have ``segment_counts()`` (a :class:`~multipark.dataset.torch_dataset.ShardDataset`).
    Items are the parent's items; ``segment_counts()`` is the parent's restricted to them, so that
    length-grouped batching works on the subset as on the whole set.
    """

    def __init__(self, dataset: Dataset, min_segments: int):
        if not hasattr(dataset, "segment_counts"):
            raise ValueError(f"stage2_min_segments needs a dataset with segment_counts() (ShardDataset), got "
                             f"{type(dataset).__name__}")
        counts = dataset.segment_counts()
        self.parent = dataset
        self.indices = [i for i, n in enumerate(counts) if n >= min_segments]
        self._counts = [counts[i] for i in self.indices]
        if not self.indices:
            raise ValueError(f"stage2_min_segments={min_segments}: no training sample has that many segments "
                             f"(the longest has {max(counts, default=0)})")

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, i: int):
        return self.parent[self.indices[i]]

    def segment_counts(self) -> list[int]:
        """Per item of the subset, the segments of its GT path."""
        return list(self._counts)


def stage_dataset(dataset: Dataset, min_segments: int, stage: int) -> Dataset:
    """The samples that batches of ``stage`` are drawn from: the whole set, or in stage 2 with
    ``min_segments > 0`` its :class:`SegmentSubset`."""
    if stage == 2 and min_segments > 0:
        return SegmentSubset(dataset, min_segments)
    return dataset
