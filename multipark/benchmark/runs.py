"""A run's effective training config (base + budget + seed + overrides), and runs that share one.

The effective config of a run is, in order: its base config; the spec's ``common`` overrides;
its own overrides; then the budget and the seed for every step count and seed field that no
override set. Two runs whose effective configs are equal (speed and pausing fields aside) and
that start from the same weights (``init_from_run``: runs of one effective config, or none) are
trained once: the first name in the spec owns the run folder, the others share it.
"""

from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import asdict, dataclass
from pathlib import Path

from multipark.benchmark.spec import BenchmarkSpec, RunSpec
from multipark.io.errors import InputError
from multipark.model.config import CAMERA_FIELDS, ModelConfig
from multipark.training.config import TrainConfig, load_config

# fields that change no number a run computes (speed, display, where a run pauses: it resumes exactly)
NOT_FINGERPRINTED = ("num_threads", "num_workers", "progress", "stop_at_step")
FREE_FORM = ("vehicle",)  # sections whose keys are not listed in the base config's dict


@dataclass(frozen=True, eq=False)
class Run:
    """A run to train (possibly under several spec names); one object per effective config, compared by identity."""

    name: str  # the owner: first spec name with this config, names the run folder
    names: tuple[str, ...]  # every spec name sharing it
    base: str  # the owner's base config
    overrides: dict  # the owner's overrides
    config: TrainConfig  # effective config
    fingerprint: str  # hash of the effective config (see fingerprint)
    from_run: str | None = None  # a finished run folder of this config to take instead of training (spec)
    init_from_run: str | None = None  # the spec run whose final weights start this one (spec)
    donor_fingerprint: str | None = None  # that run's fingerprint (its own donor's folded in)

    @property
    def method(self) -> str:
        return self.config.model.method


def apply_overrides(d: dict, overrides: dict, where: str) -> set[str]:
    """Set dotted (or nested-mapping) overrides into the config mapping ``d`` in place.

    Returns:
        The dotted names set.

    Raises:
        InputError: a key that names no field of ``d`` (``field`` is ``where.KEY``).
    """
    done: set[str] = set()
    for key, value in overrides.items():
        parts = str(key).split(".")
        node, path = d, []
        for i, part in enumerate(parts):
            path.append(part)
            last = i == len(parts) - 1
            free = bool(path[:-1]) and path[0] in FREE_FORM
            if not isinstance(node, dict) or (part not in node and not free):
                raise InputError("names no field of the base config", field=f"{where}.{key}")
            if last:
                if isinstance(value, dict) and isinstance(node.get(part), dict) and part not in FREE_FORM:
                    done |= {f"{'.'.join(path)}.{k}" for k in apply_overrides(node[part], value, f"{where}.{key}")}
                else:
                    node[part] = copy.deepcopy(value)
                    done.add(".".join(path))
            else:
                node = node[part]
    return done


def _fill_missing(d: dict, full: dict) -> None:
    """Add to the config mapping ``d`` every field of ``full`` (every field at its default) that it lacks."""
    for k, v in full.items():
        if k not in d:
            d[k] = v
        elif isinstance(v, dict) and isinstance(d[k], dict) and k not in FREE_FORM:
            _fill_missing(d[k], v)


def fingerprint(config: TrainConfig, init_from_run: str | None = None) -> str:
    """A short hash of the effective config, :data:`NOT_FINGERPRINTED` fields left out, and of the run
    whose weights start it (``init_from_run``; none: the hash of the config alone, as before)."""
    d = {k: v for k, v in config.to_dict().items() if k not in NOT_FINGERPRINTED}
    if init_from_run is not None:
        d["benchmark.init_from_run"] = init_from_run
    return hashlib.sha1(json.dumps(d, sort_keys=True).encode()).hexdigest()[:12]


def effective_config(spec: BenchmarkSpec, name: str, run: RunSpec) -> TrainConfig:
    """The config run ``name`` trains with (module docstring).

    Raises:
        InputError: the base config is missing or bad, an override names no field, or the result is invalid.
    """
    where = f"runs.{name}"
    try:
        d = load_config(run.base).to_dict()
    except FileNotFoundError:
        raise InputError(f"no such base config {run.base!r}", file=spec.path, field=f"{where}.base") from None
    except (ValueError, TypeError) as e:
        raise InputError(f"base config {run.base!r}: {' '.join(str(e).split())}", file=spec.path,
                         field=f"{where}.base") from None
    # the camera fields, which a raster config's mapping leaves out, may be overridden too (a camera-mode run of
    # a raster base: model.input_mode: camera)
    if isinstance(d.get("model"), dict):
        defaults = {**ModelConfig(input_mode="camera").to_dict(), "input_mode": ModelConfig().input_mode}
        for k in CAMERA_FIELDS:
            if k in defaults:  # (a field that to_dict omits at its default is filled below, as the others)
                d["model"].setdefault(k, defaults[k])
    # so are the other fields a config's mapping leaves out at their defaults (to keep old fingerprints)
    _fill_missing(d, json.loads(json.dumps(asdict(TrainConfig()))))
    try:
        explicit = apply_overrides(d, spec.common, "common") | apply_overrides(d, run.overrides, f"{where}.overrides")
        method = ModelConfig.from_dict(d["model"]).method
    except InputError as e:
        raise e.located(file=spec.path) from None
    except (ValueError, TypeError) as e:
        raise InputError(" ".join(str(e).split()), file=spec.path, field=f"{where}.overrides") from None
    b = spec.budget
    if "stage2_steps" not in explicit:
        d["stage2_steps"] = b.stage2_steps if method in b.stage2_methods else 0
    if "stage1_steps" not in explicit:
        d["stage1_steps"] = b.stage1_steps + (b.stage2_steps if b.equal_steps and d["stage2_steps"] == 0 else 0)
    if "seed" not in explicit:
        d["seed"] = spec.seed
    try:
        return TrainConfig.from_dict(d)
    except InputError as e:
        raise InputError(e.reason, file=spec.path, field=f"{where}.overrides.{e.field}" if e.field else where) from None
    except (ValueError, TypeError, ArithmeticError) as e:
        raise InputError(" ".join(str(e).split()), file=spec.path, field=f"{where}.overrides") from None


def resolve_runs(spec: BenchmarkSpec) -> dict[str, Run]:
    """Every spec run name -> its :class:`Run`; names with equal effective configs map to one Run."""
    by_print: dict[str, list[str]] = {}
    configs: dict[str, TrainConfig] = {}
    for name, run in spec.runs.items():
        cfg = effective_config(spec, name, run)
        if run.init_from_run is not None and cfg.init_from:
            raise InputError(f"starts from run {run.init_from_run!r}'s weights, but its config already starts from "
                             f"{cfg.init_from!r} (init_from); name one of them", file=spec.path,
                             field=f"runs.{name}.init_from_run")
        configs[name] = cfg
    donor_keys = {name: _donor_key(spec, configs, run.init_from_run) for name, run in spec.runs.items()}
    for name in spec.runs:
        by_print.setdefault(fingerprint(configs[name], donor_keys[name]), []).append(name)
    out: dict[str, Run] = {}
    for fp, names in by_print.items():
        owner = names[0]
        donors = list(dict.fromkeys(spec.runs[n].from_run for n in names if spec.runs[n].from_run))
        if len(donors) > 1:
            raise InputError(f"runs {', '.join(names)} are one run but name different finished folders "
                             f"({', '.join(donors)}); name one", file=spec.path, field=f"runs.{names[-1]}.from_run")
        run = Run(name=owner, names=tuple(names), base=spec.runs[owner].base,
                  overrides=dict(spec.runs[owner].overrides), config=configs[owner], fingerprint=fp,
                  from_run=donors[0] if donors else None, init_from_run=spec.runs[owner].init_from_run,
                  donor_fingerprint=donor_keys[owner])
        out.update({n: run for n in names})
    return out


def _donor_key(spec: BenchmarkSpec, configs: dict[str, TrainConfig], name: str | None) -> str | None:
    """What identifies the run ``name`` whose weights start another: its effective config's fingerprint (from
    ``configs``, every run's; its own donor's folded in, recursively), so that two runs started from runs of one
    config are one run."""
    if name is None:
        return None
    return fingerprint(configs[name], _donor_key(spec, configs, spec.runs[name].init_from_run))


def run_folder_record(run: Run) -> dict:
    """What ``OUT/runs/NAME/benchmark.json`` holds: the names, the fingerprint and the effective config."""
    return {"names": list(run.names), "fingerprint": run.fingerprint, "base": run.base, "overrides": run.overrides,
            **({"init_from_run": run.init_from_run, "donor_fingerprint": run.donor_fingerprint}
               if run.init_from_run else {}), "config": run.config.to_dict()}


def _flat(d: dict, prefix: str = "") -> dict[str, object]:
    """Nested config mapping -> ``{"a.b.c": value}``; free-form sections stay whole."""
    out: dict[str, object] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and k not in FREE_FORM:
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def same_config(recorded: object, config: TrainConfig) -> bool:
    """Whether a run folder's recorded effective config (a mapping) trains as ``config`` does.

    Equal up to :data:`NOT_FINGERPRINTED` fields, and up to fields that the recording predates:
    a field missing from the record matches when ``config`` leaves it at its default, which is
    what code of the record's time did (new options are off by default). A field the record
    has and ``config`` lacks never matches.
    """
    if not isinstance(recorded, dict):
        return False
    old, new = _flat(recorded), _flat(config.to_dict())
    default = _flat(TrainConfig().to_dict())
    for key in set(old) | set(new):
        if key.split(".")[0] in NOT_FINGERPRINTED:
            continue
        if key not in new:
            return False
        if key not in old:
            if key not in default or new[key] != default[key]:
                return False
        elif json.dumps(old[key], sort_keys=True) != json.dumps(new[key], sort_keys=True):
            return False
    return True


def check_run_folder(run: Run, folder: Path) -> None:
    """Refuse a run folder trained from another effective config (the spec changed since).

    The recorded fingerprint must match, or the recorded config must be :func:`same_config`.

    Raises:
        InputError: naming the folder.
    """
    from multipark.io.atomic import read_json

    record = folder / "benchmark.json"
    if not record.exists():
        return
    old = read_json(record)
    if not isinstance(old, dict) or not (old.get("fingerprint") == run.fingerprint
                                         or (same_config(old.get("config"), run.config)
                                             and old.get("donor_fingerprint") == run.donor_fingerprint)):
        raise InputError(f"run {run.name!r} there was trained from another effective config (the spec's budget, "
                         f"seed or overrides changed); move the folder away or use another --out", file=str(folder))
