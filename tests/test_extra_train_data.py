"""``data.extra_train``: more training datasets beside ``train_dir``, each built from its recipe and read together."""

from __future__ import annotations

import pytest

from multipark.training import TrainConfig
from multipark.training.data_spec import DataSpec
from multipark.training.datasets import prepare_data


def _recipe(path, seed: int, slot: str):
    path.write_text(f"dataset:\n  scenes: 2\n  seed: {seed}\n  shard_size: 2\n  difficulty_mix: {{normal: 1.0}}\n"
                    f"  type_mix: {{{slot}: 1.0}}\n  along_starts: 0\n  shift_starts: false\n")
    return str(path)


def test_extra_datasets_are_built_and_read_with_the_main_one(tmp_path):
    main = _recipe(tmp_path / "main.yaml", 5, "perpendicular")
    extra = _recipe(tmp_path / "extra.yaml", 6, "parallel")
    data = dict(train_dir=str(tmp_path / "train"), train_dataset=main, val_scenes=0, workers=1, max_points=64)
    alone, _ = prepare_data(TrainConfig(data=data, progress=False), report=False)
    both, _ = prepare_data(TrainConfig(data={**data, "extra_train": [{"dir": str(tmp_path / "more"),
                                                                      "dataset": extra}]}, progress=False),
                           report=False)
    assert (tmp_path / "more" / "dataset.json").exists()
    assert len(both) > len(alone)
    types = {both.scene(ref).slot_type for ref, _, _ in both._items}
    assert types == {"perpendicular", "parallel"}
    assert len(both.segment_counts()) == len(both)


def test_a_config_without_extra_datasets_reads_as_before():
    assert "extra_train" not in DataSpec().to_dict()
    d = DataSpec(extra_train=[{"dir": "runs/data/more", "dataset": "x"}]).to_dict()
    assert d["extra_train"] == [{"dir": "runs/data/more", "dataset": "x"}]
    assert DataSpec.from_dict(d) == DataSpec(**d)


@pytest.mark.parametrize("entry, words", [
    ({"dir": "runs/data/more"}, "keys dir and dataset"),
    ({"dir": "", "dataset": "x"}, "non-empty strings"),
    ({"dir": "runs/data/train", "dataset": "x"}, "already a training or the validation directory"),
    ({"dir": "runs/data/val", "dataset": "x"}, "already a training or the validation directory"),
    ("runs/data/more", "expected a mapping"),
])
def test_a_bad_extra_dataset_entry_is_refused_naming_it(entry, words):
    with pytest.raises(ValueError, match=r"data\.extra_train\[0\]") as e:
        DataSpec(extra_train=[entry])
    assert words in str(e.value)


def test_a_missing_extra_recipe_is_named_by_its_field(tmp_path):
    from multipark.io.errors import InputError

    main = _recipe(tmp_path / "main.yaml", 5, "perpendicular")
    data = dict(train_dir=str(tmp_path / "train"), train_dataset=main, val_scenes=0, workers=1, max_points=64,
                extra_train=[{"dir": str(tmp_path / "more"), "dataset": str(tmp_path / "nothere.yaml")}])
    with pytest.raises(InputError, match=r"nothere\.yaml: field 'data\.extra_train\[0\]\.dataset': no such config"):
        prepare_data(TrainConfig(data=data, progress=False), report=False)
    assert not (tmp_path / "train").exists()  # refused before anything is built
