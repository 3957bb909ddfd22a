"""Train / validation / test split by seed.

Scenes are deterministic from ``(difficulty, slot_type, seed, index)`` and a lot is drawn from
``(seed, lot index)``, so scenes of different seeds never share a lot. Training datasets use
any seed below :data:`RESERVED_SEED_START`; validation and the fixed test suites use the
reserved seeds below, which a dataset config refuses.

The fixed test suites (200 scenes per difficulty, mixed slot types) are written by
``multipark suites --out DIR`` (:func:`write_test_suites`).
"""

from __future__ import annotations

import os
from pathlib import Path

from multipark.io.errors import InputError

RESERVED_SEED_START = 1000  # seeds from here on are never trained on
VAL_SEED = 1000  # validation scenes
TEST_SEED = 1001  # the fixed test suites
SUITE_DIFFICULTIES = ("normal", "complex", "extreme")
SUITE_SIZE = 200


def check_training_seed(seed: int) -> None:
    """Refuse a training seed that would overlap validation or test scenes."""
    if seed >= RESERVED_SEED_START:
        raise InputError(f"seed {seed} is reserved for validation and test scenes (use a seed below "
                         f"{RESERVED_SEED_START})", field="seed")


def suite_path(root: str | os.PathLike, difficulty: str) -> Path:
    return Path(root) / f"test-{difficulty}.json"


def write_test_suites(root: str | os.PathLike, count: int = SUITE_SIZE) -> list[Path]:
    """Write the fixed test suites ``test-{normal,complex,extreme}.json`` into ``root``."""
    from multipark.io.atomic import check_folder_writable
    from multipark.io.scene_io import write_scenes
    from multipark.scenes.generator import generate_scenes

    root = check_folder_writable(root)
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create: {e.strerror}", file=str(root)) from None
    out = []
    for d in SUITE_DIFFICULTIES:
        scenes = generate_scenes(d, "mixed", count, TEST_SEED)
        p = suite_path(root, d)
        write_scenes(p, scenes, extra={"suite": {"difficulty": d, "type": "mixed", "count": count,
                                                 "seed": TEST_SEED}})
        out.append(p)
    return out
