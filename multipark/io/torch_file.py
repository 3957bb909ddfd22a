"""Reading ``torch.save`` files as data, never as code.

Checkpoints and exported weights are read with ``torch.load(weights_only=True)``: the unpickler
accepts tensors, containers and plain values only, so a crafted file whose pickle names any other
callable (``os.system``, a class of its own, ...) is refused before anything in it runs.
"""

from __future__ import annotations

from pathlib import Path

from multipark.io.errors import InputError


def read_torch_file(path: str | Path, map_location: str = "cpu", what: str = "MultiPark checkpoint") -> dict:
    """The dict a ``torch.save`` file holds, unpickled with ``weights_only=True``.

    Raises:
        FileNotFoundError: no such file.
        InputError: a folder, not a torch file, a file holding anything but tensors and plain
            values (a pickle that would run code is refused here, unexecuted), or not a dict.
    """
    import pickle

    import torch

    path = Path(path)
    if path.is_dir():
        raise InputError(f"is a directory, expected a {what} file", file=str(path))
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    try:
        state = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as e:
        raise InputError(f"not a {what}: it holds objects other than tensors and plain values, which are not "
                         f"loaded ({short_text(e)})", file=str(path)) from None
    except Exception as e:  # a torch file that is truncated or no torch file at all raises many types
        raise InputError(f"not a {what} ({type(e).__name__}: {short_text(e)})", file=str(path)) from None
    if not isinstance(state, dict):
        raise InputError(f"not a {what} (it holds a {type(state).__name__}, not a dict)", file=str(path))
    return state


def short_text(e: BaseException, limit: int = 160) -> str:
    """An exception's message on one line, at most ``limit`` characters."""
    text = " ".join(str(e).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."
