"""Dataset configuration: what to generate, in which mix, and how the expert is run."""

from __future__ import annotations

import hashlib
import json
import math
import numbers
from dataclasses import asdict, dataclass, field, fields

import yaml

from multipark.io.config_check import check_types, yaml_error_text
from multipark.io.errors import InputError

DATASET_FORMAT_VERSION = 1


def _shown(v) -> str:
    """A number as a reader would write it: ``1000000`` as ``1,000,000``, a huge one as ``1e+21``."""
    if isinstance(v, numbers.Integral) and abs(v) < 10 ** 15:
        return f"{v:,}"
    return f"{float(v):g}"


# Upper bounds of the counts and sizes, each far beyond any sensible dataset and well below what
# exhausts a machine: a value past one is a typo (``pieces: 1000000000`` would allocate gigabytes
# per segment, ``scenes: 10**21`` would never finish), refused before any work starts.
LIMITS: dict[str, tuple[int | float, str]] = {
    "scenes": (1_000_000, "about 140 CPU-hours of expert planning"),
    "seed": (2 ** 32 - 1, "the generator's seed range"),
    "shard_size": (1_000, "a shard's scenes are planned and held in memory together"),
    "expert_max_expansions": (1_000_000, "about 10 minutes of search per scene"),
    "expert_time_limit": (3_600.0, "one hour per scene"),
    "along_starts": (100, "extra samples per solution"),
    "max_segments": (64, "gear segments per solution; the default model's N_s is 12"),
    "pieces": (256, "pieces per curvature chunk; the model's N_p is 16"),
}


@dataclass(frozen=True)
class DatasetConfig:
    """A dataset recipe. Two directories built from equal configs hold byte-identical shards
    (on one machine, unless the expert's time cap fires: the shards count such scenes)."""

    scenes: int = 3000  # number of scenes (lots × targets) to generate
    seed: int = 0  # generator seed; test suites use other seeds (multipark.dataset.splits)
    difficulty_mix: dict = field(default_factory=lambda: {"normal": 0.4, "complex": 0.35, "extreme": 0.25})
    # share of scenes per difficulty (normalised)
    type_mix: dict = field(default_factory=lambda: {"perpendicular": 0.4, "parallel": 0.3, "angled": 0.3})
    # share of scenes per slot type (normalised)
    shard_size: int = 50  # scenes per shard file
    expert_max_expansions: int = 6000  # the expert's budget per scene: search expansions, all solutions together
    expert_time_limit: float = 30.0  # safety cap on the expert's wall time per scene [s]; counted when it fires
    shift_starts: bool = True  # also start samples at every gear shift point of each solution
    along_starts: int = 1  # extra samples at random points along the first segment of each solution
    max_segments: int = 8  # solutions with more gear segments are not used as samples
    pieces: int = 16  # N_p: pieces per curvature chunk stored with each segment
    far_start_share: float = 0.0  # share of lots whose starts are drawn farther along the aisle
    far_start_along: float = 14.0  # those lots' along-aisle start range [m] (StartSampling's: 7.5 bay, 9 parallel)

    def __post_init__(self):
        for name in ("scenes", "shard_size", "pieces", "max_segments", "expert_max_expansions", "seed",
                     "along_starts"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, numbers.Integral):
                raise InputError(f"expected a whole number, got {v!r}", field=name)
        for name in ("scenes", "shard_size", "pieces", "max_segments", "expert_max_expansions"):
            if getattr(self, name) <= 0:
                raise InputError(f"must be positive, got {getattr(self, name)}", field=name)
        for name in ("seed", "along_starts"):
            if getattr(self, name) < 0:
                raise InputError(f"must not be negative, got {getattr(self, name)}", field=name)
        t = self.expert_time_limit
        if isinstance(t, bool) or not isinstance(t, numbers.Real) or not t > 0:
            raise InputError(f"must be a positive number of seconds, got {t!r}", field="expert_time_limit")
        f = self.far_start_share
        if isinstance(f, bool) or not isinstance(f, numbers.Real) or not 0 <= f <= 1:
            raise InputError(f"must be a share within [0, 1], got {f!r}", field="far_start_share")
        a = self.far_start_along
        if isinstance(a, bool) or not isinstance(a, numbers.Real) or not 0 < a <= 100:
            raise InputError(f"must be a distance within (0, 100] m, got {a!r}", field="far_start_along")
        for name, (limit, why) in LIMITS.items():
            v = getattr(self, name)
            if v > limit:
                raise InputError(f"must be at most {_shown(limit)} ({why}), got {_shown(v)}", field=name)
        for name, allowed in (("difficulty_mix", ("normal", "complex", "extreme")),
                              ("type_mix", ("perpendicular", "parallel", "angled"))):
            mix = getattr(self, name)
            if not isinstance(mix, dict) or not mix:
                raise InputError("expected a mapping of name to share", field=name)
            for k, v in mix.items():
                if k not in allowed:
                    raise InputError(f"unknown key {k!r}, expected one of {', '.join(allowed)}", field=name)
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                    raise InputError(f"share of {k!r} must be a non-negative number", field=name)
            if sum(mix.values()) <= 0:
                raise InputError("shares sum to zero", field=name)

    @property
    def num_shards(self) -> int:
        return (self.scenes + self.shard_size - 1) // self.shard_size

    def to_dict(self) -> dict:
        """The recipe's fields; the far-start ones only when used (a recipe without them reads as before)."""
        d = asdict(self)
        if not self.far_start_share:
            d.pop("far_start_share")
            d.pop("far_start_along")
        return d

    def digest(self) -> str:
        """A short hash of everything that changes the samples."""
        text = json.dumps({"format": DATASET_FORMAT_VERSION, **self.to_dict()}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @classmethod
    def from_dict(cls, d: dict, source: str = "config") -> DatasetConfig:
        if not isinstance(d, dict):
            raise InputError("expected a mapping", file=source)
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise InputError(f"unknown key {unknown[0]!r}", file=source, field=unknown[0])
        try:
            check_types(cls, d)
            return cls(**d)
        except InputError as e:
            raise e.located(file=source) from None
        except TypeError as e:
            raise InputError(str(e), file=source) from None

    @classmethod
    def from_yaml(cls, path: str) -> DatasetConfig:
        try:
            with open(path, encoding="utf-8") as f:
                d = yaml.safe_load(f) or {}
        except FileNotFoundError:
            raise InputError("no such file", file=path) from None
        except yaml.YAMLError as e:
            raise InputError(yaml_error_text(e), file=path) from None
        except IsADirectoryError:
            raise InputError("is a directory, expected a YAML file", file=path) from None
        except (OSError, UnicodeDecodeError) as e:
            raise InputError(f"cannot read YAML: {' '.join(str(e).split())}", file=path) from None
        return cls.from_dict(d.get("dataset", d) if isinstance(d, dict) else d, source=path)
