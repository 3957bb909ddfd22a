"""The training configuration: one dataclass (every field commented) with model / loss / noise parts, from YAML."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import yaml

from multipark.model.config import ModelConfig
from multipark.training.data_spec import DataSpec
from multipark.model.loss_config import LossConfig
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
    num_workers: int = 0  # DataLoader worker processes
    stage1_steps: int = 5000  # teacher-forcing steps (paper Eq. 7)
    stage2_steps: int = 800  # argmax-finetuning steps (Eq. 8); 0 = ablation "w/o argmax finetuning"
    lr: float = 5e-4  # peak AdamW learning rate of stage 1
    stage2_lr: float = 1e-4  # peak learning rate of stage 2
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

    def __post_init__(self) -> None:
        if isinstance(self.model, dict):
            self.model = ModelConfig.from_dict(self.model)
        if isinstance(self.loss, dict):
            self.loss = LossConfig.from_dict(self.loss)
        if isinstance(self.noise, dict):
            self.noise = NoiseConfig.from_dict(self.noise)
        if isinstance(self.data, dict):
            self.data = DataSpec.from_dict(self.data)
        self.betas = tuple(float(b) for b in self.betas)
        unknown = sorted(set(self.vehicle) - set(Vehicle.__dataclass_fields__))
        if unknown:
            raise ValueError(f"vehicle: unknown field(s) {', '.join(unknown)}")
        if self.batch_size < 1 or self.stage1_steps < 0 or self.stage2_steps < 0:
            raise ValueError("batch_size must be >= 1 and the stage step counts >= 0")
        if self.stage1_steps + self.stage2_steps == 0:
            raise ValueError("stage1_steps + stage2_steps is 0: nothing to train")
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
        d["data"] = self.data.to_dict()
        d["betas"] = list(self.betas)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"train config: unknown field(s) {', '.join(unknown)}")
        return cls(**d)


def load_config(path: str | Path) -> TrainConfig:
    """Read a YAML training config; a bare name (``"multipark_cpu"``) refers to ``multipark/configs/``.

    Raises:
        FileNotFoundError, ValueError: missing file, malformed YAML or unknown fields (the message names them).
    """
    p = Path(path)
    if not p.exists() and not p.suffix and (CONFIG_DIR / f"{p.name}.yaml").exists():
        p = CONFIG_DIR / f"{p.name}.yaml"
    if not p.exists():
        raise FileNotFoundError(f"{path}: no such config file")
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8")) or {}
    except yaml.YAMLError as e:
        raise ValueError(f"{p}: malformed YAML: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{p}: expected a mapping at the top level")
    try:
        return TrainConfig.from_dict(data)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{p}: {e}") from None


def save_config(config: TrainConfig, path: str | Path) -> None:
    """Write a config as YAML."""
    Path(path).write_text(yaml.safe_dump(config.to_dict(), sort_keys=False), encoding="utf-8")
