"""Training MultiPark: config, data plumbing, perception noise, the two-stage loop, checkpoints.

- :func:`train` ``(config, dataset_train, dataset_val, out_dir, resume=False, val_hook=None) -> Path``
- :func:`load_checkpoint` — a checkpoint dict, read as data (loading a network for inference: :mod:`multipark.model.load`)
- :class:`TrainConfig`, :func:`load_config` (YAML; bare names refer to ``multipark/configs/``)
- :func:`collate` — per-sample dicts of the batch contract -> batch
- :class:`PerceptionNoise` / :class:`NoiseConfig` — input-raster corruption
- :class:`SyntheticParkingDataset` — hand-made arcs in the batch contract (smoke runs, tests)
"""

from multipark.training.checkpoint import load_checkpoint
from multipark.training.collate import collate
from multipark.training.config import TrainConfig, load_config, save_config
from multipark.training.perception_noise import NoiseConfig, PerceptionNoise
from multipark.training.synthetic import SyntheticParkingDataset
from multipark.training.train_loop import train
from multipark.training.validation import rollout_dataset, rollout_metrics, validate

__all__ = ["NoiseConfig", "PerceptionNoise", "SyntheticParkingDataset", "TrainConfig", "collate", "load_checkpoint",
           "load_config", "rollout_dataset", "rollout_metrics", "save_config", "train", "validate"]
