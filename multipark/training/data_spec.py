"""Where a training run's data comes from: dataset directories and the recipes that build them."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from pathlib import Path

SAMPLE_KINDS = ("full", "shift", "along")  # the sample kinds a dataset holds (multipark.dataset.samples)


@dataclass
class DataSpec:
    """Training and validation data of a run (paths are relative to the working directory).

    ``multipark train`` builds a missing or incomplete dataset directory from its recipe first
    (resumable), so one command goes from nothing to a checkpoint.
    """

    train_dir: str = "runs/data/train"  # training dataset directory
    train_dataset: str = "dataset_default"  # dataset YAML (a bare name refers to multipark/configs/)
    val_dir: str = "runs/data/val"  # validation dataset directory
    val_scenes: int = 120  # validation scenes (mixed, seed multipark.dataset.splits.VAL_SEED)
    workers: int = 2  # expert processes when a dataset has to be built
    max_points: int = 512  # obstacle outline points per sample for the EC-ESDF loss
    kinds: tuple[str, ...] = ("full", "shift", "along")  # sample kinds used for training
    extra_train: tuple[dict, ...] = ()  # more training datasets, read with train_dir: a list of
    # {dir: DIR, dataset: YAML}, each built from its recipe when missing (validation comes from train_dataset's)

    def __post_init__(self) -> None:
        self.kinds = tuple(self.kinds)
        if self.val_scenes < 0 or self.workers < 1 or self.max_points < 1:
            raise ValueError("data: val_scenes must be >= 0, workers and max_points >= 1")
        bad = [k for k in self.kinds if k not in SAMPLE_KINDS]
        if bad or not self.kinds:
            raise ValueError(f"data.kinds: expected one or more of {', '.join(SAMPLE_KINDS)}, got {list(self.kinds)}")
        self.extra_train = tuple(dict(e) if isinstance(e, dict) else e for e in self.extra_train)
        dirs = [Path(self.train_dir).absolute()]
        for n, e in enumerate(self.extra_train):
            where = f"data.extra_train[{n}]"
            if not isinstance(e, dict) or set(e) != {"dir", "dataset"}:
                raise ValueError(f"{where}: expected a mapping with the keys dir and dataset, got {e!r}")
            if not all(isinstance(e[k], str) and e[k] for k in ("dir", "dataset")):
                raise ValueError(f"{where}: dir and dataset must be non-empty strings, got {e!r}")
            if Path(e["dir"]).absolute() in dirs + [Path(self.val_dir).absolute()]:
                raise ValueError(f"{where}: dir {e['dir']!r} is already a training or the validation directory")
            dirs.append(Path(e["dir"]).absolute())

    @property
    def train_sources(self) -> list[tuple[str, str]]:
        """``(directory, recipe)`` of every training dataset: ``train_dir`` first, then ``extra_train``."""
        return [(self.train_dir, self.train_dataset)] + [(e["dir"], e["dataset"]) for e in self.extra_train]

    def to_dict(self) -> dict:
        d = asdict(self)
        d["kinds"] = list(self.kinds)
        d["extra_train"] = [dict(e) for e in self.extra_train]
        if not self.extra_train:
            d.pop("extra_train")  # a config without extra datasets reads (and is fingerprinted) as before
        return d

    @classmethod
    def from_dict(cls, d: dict) -> DataSpec:
        unknown = sorted(set(d) - {f.name for f in fields(cls)})
        if unknown:
            raise ValueError(f"data: unknown field(s) {', '.join(unknown)}")
        return cls(**d)
