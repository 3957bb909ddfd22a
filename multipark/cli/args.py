"""Shared argparse pieces: a parser whose errors are one line, and checked argument types."""

from __future__ import annotations

import argparse
import sys


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser that reports a usage error as a single stderr line (exit 2)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        sys.stderr.write(f"{self.prog}: error: {' '.join(message.split())} (see --help)\n")
        raise SystemExit(2)


MAX_WORKERS = 256  # processes or threads one machine can sensibly run
MAX_SEED = 2**32 - 1  # numpy's seed range
MAX_SECONDS = 3600.0  # the longest time limit a verb takes


def _int_within(text: str, low: int, high: int) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < low:
        raise argparse.ArgumentTypeError(f"must be at least {low}, got {v}" if low else
                                         f"must not be negative, got {v}")
    if v > high:
        raise argparse.ArgumentTypeError(f"must be at most {high}, got {v}")
    return v


def int_within(low: int, high: int):
    """An argument type: an integer in ``[low, high]`` (its name shows in usage errors)."""
    def parse(text: str) -> int:
        return _int_within(text, low, high)

    parse.__name__ = f"integer in [{low}, {high}]"
    return parse


def positive_int(text: str) -> int:
    """An integer in ``[1, MAX_WORKERS]``: a count of workers or threads."""
    return _int_within(text, 1, MAX_WORKERS)


def nonneg_int(text: str) -> int:
    """An integer in ``[0, MAX_SEED]``: a seed or an index."""
    return _int_within(text, 0, MAX_SEED)


def positive_float(text: str) -> float:
    """A finite number > 0 (at most :data:`MAX_SECONDS`: an hour is the longest time limit any verb takes)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v > 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    if v > MAX_SECONDS:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_SECONDS:g}, got {text}")
    return v
