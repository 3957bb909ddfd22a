"""How the benchmark scripts name a run's first-segment branching in their reports."""

from __future__ import annotations


def branches_text(top_k: int | None, beam: int, rollout: int) -> str:
    """``top_k`` as given (``None``: each decoding's default, ``beam`` and ``rollout``), for a report."""
    if top_k is not None:
        return f"{top_k} first-segment branches per gear"
    return f"each decoding's default first-segment branches per gear ({beam} with the beam, {rollout} with the rollout)"
