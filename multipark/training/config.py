"""The training configuration: one dataclass (every field commented) with model / loss / noise parts, from YAML."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import yaml

from multipark.io.config_check import check_types, yaml_error_text
from multipark.io.errors import InputError
from multipark.model.config import ModelConfig, check_model_values
from multipark.model.load import vehicle_of
from multipark.model.loss_config import LossConfig
from multipark.training.data_spec import DataSpec
from multipark.training.perception_noise import NoiseConfig
from multipark.vehicle import Vehicle

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"


@dataclass
class TrainConfig:
    """Everything a training run needs besides the data."""

    model: ModelConfig = field(default_factory=ModelConfig)  # network
    loss: LossConfig = field(default_factory=LossConfig)  # loss weights and ablation switches
    noise: NoiseConfig = field(default_factory=NoiseConfig)  # perception-noise augmentation
    data: DataSpec = field(default_factory=DataSpec)  # dataset directories and recipes (multipark train)
    vehicle: dict = field(default_factory=dict)  # Vehicle fields; {} = the default vehicle (DESIGN.md §5)
    seed: int = 0  # seeds model init, sampling order, noise and dropout
    device: str = "cpu"  # "cpu", "cuda", "cuda:N" or "auto"; under torchrun with CUDA: cuda:LOCAL_RANK
    num_threads: int = 0  # torch.set_num_threads per process; 0 leaves torch's default
    batch_size: int = 16  # samples per process and step (global batch = this x world size)
    processes: int = 1  # data-parallel processes `multipark train` starts on this machine (torch.distributed.run)
    num_workers: int = 0  # DataLoader worker processes
    length_grouping: int = 0  # > 0: batch samples of similar segment counts, sorted within windows of this many global batches (multipark/training/batching.py); 0: random batches
    stage1_steps: int = 5000  # teacher-forcing steps (paper Eq. 7)
    stage2_steps: int = 800  # argmax-finetuning steps (Eq. 8); 0 = ablation "w/o argmax finetuning"
    lr: float = 5e-4  # peak AdamW learning rate of stage 1
    stage2_lr: float = 1e-4  # peak learning rate of stage 2
    stage2_min_segments: int = 0  # > 0: stage-2 batches only from samples whose expert path has at least this many gear segments (multipark/training/stage2_focus.py); 0: every sample
    min_lr_ratio: float = 0.05  # each stage's cosine decay ends at this fraction of its peak
    warmup_steps: int = 200  # linear warmup at the start of stage 1
    weight_decay: float = 0.01  # AdamW decoupled weight decay, on weight matrices only
    betas: tuple[float, float] = (0.9, 0.999)  # AdamW betas
    grad_clip: float = 1.0  # largest global gradient norm (0: no clipping)
    log_every: int = 20  # a CSV (and TensorBoard) row every this many steps
    val_every: int = 1000  # validation rollouts every this many steps (0: only at the end)
    val_max_samples: int = 256  # validation samples per validation (0: the whole set)
    val_batch_size: int = 32  # scenes per validation rollout batch
    val_top_k: int = 1  # first-segment branches per gear in validation rollouts (K = 2 x this)
    ckpt_every: int = 500  # write last.pt every this many steps (and at the end of a run)
    stop_at_step: int | None = None  # end this run at this global step (checkpoint written); resume=True continues
    progress: bool = True  # tqdm progress bar on rank 0
    init_from: str | None = None  # checkpoint or weights file (or a shipped one's file name, e.g. multipark_default.pt) whose tensors of the same name and shape start a fresh run (multipark/training/warm_start.py); a resumed run reads last.pt instead

    def __post_init__(self) -> None:
        if isinstance(self.model, dict):
            check_model_values(self.model)
            self.model = ModelConfig.from_dict(self.model)
        if isinstance(self.loss, dict):
            self.loss = LossConfig.from_dict(self.loss)
        if isinstance(self.noise, dict):
            self.noise = NoiseConfig.from_dict(self.noise)
        if isinstance(self.data, dict):
            self.data = DataSpec.from_dict(self.data)
        self.betas = tuple(float(b) for b in self.betas)
        vehicle_of(self.vehicle)  # ValueError: unknown fields or impossible values
        if self.batch_size < 1 or self.stage1_steps < 0 or self.stage2_steps < 0:
            raise ValueError("batch_size must be >= 1 and the stage step counts >= 0")
        if self.stage1_steps + self.stage2_steps == 0:
            raise ValueError("stage1_steps + stage2_steps is 0: nothing to train")
        for name, least in _AT_LEAST.items():
            if getattr(self, name) < least:
                raise ValueError(f"{name} must be >= {least}, got {getattr(self, name)}")
        if self.processes > 64:
            raise ValueError(f"processes must be <= 64 (processes on one machine), got {self.processes}")
        if self.stop_at_step is not None and self.stop_at_step < 1:
            raise ValueError(f"stop_at_step must be >= 1 (or null), got {self.stop_at_step}")
        if not (self.lr > 0 and self.stage2_lr > 0):
            raise ValueError(f"lr and stage2_lr must be positive, got {self.lr}, {self.stage2_lr}")
        if self.weight_decay < 0 or self.grad_clip < 0 or not 0 <= self.min_lr_ratio <= 1:
            raise ValueError("weight_decay and grad_clip must be >= 0 and min_lr_ratio within [0, 1]")
        if self.loss.w_depth > 0.0 and not self.model.depth_lift:
            raise ValueError(f"loss.w_depth = {self.loss.w_depth} supervises the camera mode's depth lift, which this "
                             "model has not (model.input_mode: camera and model.camera_depth_bins > 0)")
        if self.loss.outcome_modalities != "none" and self.loss.rollout_top_k < 1:
            raise ValueError(f"loss.rollout_top_k must be >= 1 when outcome_modalities is "
                             f"{self.loss.outcome_modalities!r}, got {self.loss.rollout_top_k}")
        if self.device not in ("cpu", "auto"):
            import torch

            try:
                torch.device(self.device)
            except RuntimeError:
                raise ValueError(f"device must be 'cpu', 'cuda', 'cuda:N' or 'auto', got {self.device!r}") from None
        vmax = self.get_vehicle().max_curvature
        if self.model.kappa_max > vmax + 1e-9:
            raise ValueError(f"model.kappa_max={self.model.kappa_max} exceeds the vehicle's 1/R_min={vmax:.4f}")

    @property
    def total_steps(self) -> int:
        return self.stage1_steps + self.stage2_steps

    def stage(self, step: int) -> int:
        """Training stage (1 or 2) of the optimizer step with 0-based index ``step``."""
        return 1 if step < self.stage1_steps else 2

    def get_vehicle(self) -> Vehicle:
        return Vehicle.from_dict(self.vehicle) if self.vehicle else Vehicle()

    def to_dict(self) -> dict:
        d = asdict(self)
        d["model"] = self.model.to_dict()
        d["loss"] = self.loss.to_dict()
        d["data"] = self.data.to_dict()
        d["betas"] = list(self.betas)
        if not self.stage2_min_segments:
            d.pop("stage2_min_segments")  # a config without the option reads (and is fingerprinted) as before
        return d

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        """A config from a mapping (YAML, checkpoint); unknown fields and values of the wrong type are refused."""
        if not isinstance(d, dict):
            raise ValueError(f"train config: expected a mapping, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"train config: unknown field(s) {', '.join(unknown)}")
        check_types(cls, d)
        return cls(**d)


# smallest allowed values of the counting fields (the step counts and batch_size are checked above)
_AT_LEAST = {"log_every": 1, "ckpt_every": 1, "val_batch_size": 1, "val_top_k": 1, "val_every": 0,
             "val_max_samples": 0, "warmup_steps": 0, "num_threads": 0, "num_workers": 0, "length_grouping": 0, "seed": 0,
             "processes": 1, "stage2_min_segments": 0}


def resolve_config(name: str | Path) -> Path:
    """A config path; a bare name (``multipark_cpu``) refers to the packaged ``multipark/configs/``.

    Raises:
        InputError: no such file.
    """
    p = Path(name)
    if not p.exists() and not p.suffix and (CONFIG_DIR / f"{p.name}.yaml").exists():
        return CONFIG_DIR / f"{p.name}.yaml"
    if not p.exists():
        raise InputError("no such config file", file=str(name))
    return p


MAX_BASE_DEPTH = 16  # longest chain of ``base:`` configs


def merge_mappings(base: dict, over: dict) -> dict:
    """``base`` with ``over`` laid on it: mappings merge key by key, everything else is replaced."""
    out = dict(base)
    for k, v in over.items():
        out[k] = merge_mappings(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def read_config_mapping(path: str | Path, _seen: tuple[Path, ...] = ()) -> dict:
    """The mapping of a YAML training config with its ``base:`` chain resolved.

    A config may name another with ``base: NAME`` (a packaged config name, or a path relative to
    the config's folder) and give only what differs: its mappings are laid over the base's key by
    key (:func:`merge_mappings`), other values replace the base's.

    Raises:
        FileNotFoundError, ValueError: missing file, malformed YAML, a ``base`` that is missing or
            names a config already in the chain (the message names the file).
    """
    p = Path(path)
    if not p.exists() and not p.suffix and (CONFIG_DIR / f"{p.name}.yaml").exists():
        p = CONFIG_DIR / f"{p.name}.yaml"
    if not p.exists():
        raise FileNotFoundError(f"{path}: no such config file")
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8")) or {}
    except yaml.YAMLError as e:
        raise ValueError(f"{p}: {yaml_error_text(e)}") from None
    except IsADirectoryError:
        raise ValueError(f"{p}: is a directory, expected a YAML file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ValueError(f"{p}: cannot read: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{p}: expected a mapping at the top level")
    if "base" not in data:
        return data
    base = data.pop("base")
    if not isinstance(base, str) or not base:
        raise ValueError(f"{p}: base must name a config (a packaged name or a path), got {base!r}")
    here = p.resolve()
    if here in _seen or len(_seen) >= MAX_BASE_DEPTH:
        raise ValueError(f"{p}: base configs form a cycle or a chain deeper than {MAX_BASE_DEPTH}")
    near = p.parent / base  # a path relative to this config's folder, else a packaged name or a path from here
    base_path = near if near.exists() else Path(base)
    try:
        parent = read_config_mapping(base_path, _seen + (here,))
    except FileNotFoundError:
        raise ValueError(f"{p}: base config {base!r} does not exist") from None
    return merge_mappings(parent, data)


def load_config(path: str | Path) -> TrainConfig:
    """Read a YAML training config (``base:`` chains resolved, :func:`read_config_mapping`); a bare name
    (``"multipark_cpu"``) refers to ``multipark/configs/``.

    Raises:
        FileNotFoundError, ValueError: missing file, malformed YAML or unknown fields (the message names them).
    """
    p = Path(path)
    data = read_config_mapping(p)
    try:
        return TrainConfig.from_dict(data)
    except (TypeError, ValueError, ArithmeticError) as e:
        raise ValueError(f"{p}: {e}") from None


def save_config(config: TrainConfig, path: str | Path) -> None:
    """Write a config as YAML."""
    Path(path).write_text(yaml.safe_dump(config.to_dict(), sort_keys=False), encoding="utf-8")
