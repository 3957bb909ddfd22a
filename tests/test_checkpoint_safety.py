"""A checkpoint is data, never code; a run resumes only with its own config; configs inherit from a base."""

from __future__ import annotations

import builtins

import pytest
import torch
import yaml

from multipark.io.errors import InputError
from multipark.model.build import build_model
from multipark.training.checkpoint import load_checkpoint, rng_state, save_checkpoint, set_rng_state
from multipark.training.config import TrainConfig, load_config
from multipark.training.resume import check_resume
from multipark.training.train_loop import make_optimizer
from tests.helpers import assert_one_line_error, run_cli, write_scene_and_plans

TINY_MODEL = {"encoder_channels": [4, 8, 8], "d_model": 16, "n_heads": 2, "n_dec_layers": 1, "ffn_dim": 32}


class _Payload:
    """Unpickles into a call that writes a marker file: what a crafted checkpoint would run."""

    def __init__(self, marker: str):
        self.marker = marker

    def __reduce__(self):
        return builtins.exec, (f"open({self.marker!r}, 'w').write('ran')",)


def test_a_checkpoint_holding_code_is_refused_and_not_run(capsys, tmp_path):
    marker = tmp_path / "payload-ran"
    cfg = TrainConfig(model=dict(TINY_MODEL), progress=False)
    evil = tmp_path / "evil.pt"
    torch.save({"format": 2, "model": build_model(cfg.model).state_dict(), "config": cfg.to_dict(),
                "extra": _Payload(str(marker))}, evil)
    scenes, _ = write_scene_and_plans(tmp_path)
    code, _, err = run_cli(capsys, "plan", scenes, "--out", tmp_path / "p.json", "--checkpoint", evil)
    line = assert_one_line_error(code, err)
    assert "not a MultiPark checkpoint" in line and "evil.pt" in line
    assert not marker.exists()
    with pytest.raises(InputError):
        load_checkpoint(evil)
    assert not marker.exists()
    torch.load(evil, weights_only=False)  # the same file, loaded as code, does run it: the test can fail
    assert marker.exists()


def _checkpoint(tmp_path, cfg: TrainConfig, step: int):
    model = build_model(cfg.model)
    opt = make_optimizer(model, cfg)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: 1.0)
    save_checkpoint(tmp_path / "last.pt", model, opt, sched, step, cfg, [rng_state()])


def test_generator_states_survive_a_data_only_load(tmp_path):
    import random

    import numpy as np

    cfg = TrainConfig(model=dict(TINY_MODEL), progress=False)
    torch.manual_seed(1), np.random.seed(2), random.seed(3)
    _checkpoint(tmp_path, cfg, 5)
    want = (torch.rand(3), np.random.rand(3), random.random())
    set_rng_state(load_checkpoint(tmp_path / "last.pt")["rng"][0])
    got = (torch.rand(3), np.random.rand(3), random.random())
    assert torch.equal(want[0], got[0]) and np.array_equal(want[1], got[1]) and want[2] == got[2]


def test_resume_refuses_another_config_and_extends_only_when_asked(tmp_path):
    cfg = TrainConfig(model=dict(TINY_MODEL), progress=False, stage1_steps=10, stage2_steps=4, lr=1e-3)
    _checkpoint(tmp_path, cfg, 6)
    check_resume(cfg, tmp_path)
    check_resume(TrainConfig.from_dict({**cfg.to_dict(), "num_threads": 2, "stop_at_step": 8}), tmp_path)
    # the file that warm-started a run is read only at its start: a run restored on another machine, where that
    # file lies elsewhere, resumes
    check_resume(TrainConfig.from_dict({**cfg.to_dict(), "init_from": "/elsewhere/final.pt"}), tmp_path)
    for change in ({"lr": 2e-3}, {"batch_size": 8}, {"seed": 1}, {"stage2_steps": 8}):
        other = TrainConfig.from_dict({**cfg.to_dict(), **change})
        with pytest.raises(InputError, match=f"{next(iter(change))} differ"):
            check_resume(other, tmp_path)
    longer = TrainConfig.from_dict({**cfg.to_dict(), "stage2_steps": 8})
    check_resume(longer, tmp_path, extend=True)
    with pytest.raises(InputError, match="cannot drop"):
        check_resume(TrainConfig.from_dict({**cfg.to_dict(), "stage1_steps": 5}), tmp_path, extend=True)


def test_train_resume_with_another_config_leaves_the_run_folder_alone(capsys, tmp_path):
    cfg = TrainConfig(model=dict(TINY_MODEL), progress=False, stage1_steps=10, stage2_steps=4)
    _checkpoint(tmp_path / "run", cfg, 6) if (tmp_path / "run").mkdir() is None else None
    (tmp_path / "run" / "config.yaml").write_text("recorded\n")
    changed = tmp_path / "t.yaml"
    changed.write_text(yaml.safe_dump({**cfg.to_dict(), "lr": 1e-2}))
    code, _, err = run_cli(capsys, "train", "--config", changed, "--out", tmp_path / "run", "--resume")
    assert "lr differ" in assert_one_line_error(code, err)
    assert (tmp_path / "run" / "config.yaml").read_text() == "recorded\n"
    code, _, err = run_cli(capsys, "train", "--config", changed, "--out", tmp_path / "run")
    assert "--resume" in assert_one_line_error(code, err)


def test_a_config_inherits_from_its_base(tmp_path):
    base = load_config("multipark_cpu")
    child = tmp_path / "child.yaml"
    child.write_text("base: multipark_cpu\nlr: 0.002\nmodel:\n  use_occ: false\n")
    c = load_config(child)
    assert c.lr == 0.002 and not c.model.use_occ and c.model.d_model == base.model.d_model
    assert c.stage1_steps == base.stage1_steps and c.data.to_dict() == base.data.to_dict()
    grand = tmp_path / "grand.yaml"
    grand.write_text("base: child.yaml\nseed: 3\n")
    g = load_config(grand)
    assert g.seed == 3 and g.lr == 0.002 and not g.model.use_occ
    (tmp_path / "a.yaml").write_text("base: b.yaml\n")
    (tmp_path / "b.yaml").write_text("base: a.yaml\n")
    with pytest.raises(ValueError, match="cycle"):
        load_config(tmp_path / "a.yaml")
    (tmp_path / "c.yaml").write_text("base: nowhere\n")
    with pytest.raises(ValueError, match="does not exist"):
        load_config(tmp_path / "c.yaml")


@pytest.mark.parametrize("name", ["goalstatus_cpu", "onlyreg_cpu", "parkinge2e_cpu", "parkingmlp_cpu",
                                  "transfuser_cpu", "transparking_cpu"])
def test_baseline_configs_state_only_how_they_differ(name):
    from multipark.training.config import read_config_mapping, resolve_config

    raw = yaml.safe_load(resolve_config(name).read_text())
    assert raw.get("base") == "multipark_cpu" and len(yaml.safe_dump(raw).splitlines()) < 30
    merged = read_config_mapping(resolve_config(name))
    base = load_config("multipark_cpu").to_dict()
    cfg = load_config(name).to_dict()
    assert cfg["data"] == base["data"] and cfg["stage1_steps"] == base["stage1_steps"] and "base" not in merged
