"""Seed streams of a training run, derived from its one seed.

Every random draw of a run comes from a stream named here, so a run is a function of its
seed and a resumed run draws exactly what the uninterrupted one would have: the gusts of
iteration i in environment e depend only on (seed, i, e), never on what ran before. The
streams are `gustctrl.evaluation.training_rng` streams, which never coincide with the
evaluation case sets.
"""

from __future__ import annotations

import numpy as np

from gustctrl.evaluation import training_rng

__all__ = ["env_seeds", "stream_seed"]

# One key per purpose, so that no two purposes share a stream. 0x7472 = "tr".
_TAG = 0x7472
_PURPOSES = {"rollout": 1, "pretrain": 2, "update": 3, "torch": 4}


def _rng(seed: int, purpose: str, *key: int) -> np.random.Generator:
    if purpose not in _PURPOSES:
        raise ValueError(f"purpose must be one of {sorted(_PURPOSES)}, got {purpose!r}")
    return training_rng(int(seed), _TAG, _PURPOSES[purpose], *(int(k) for k in key))


def stream_seed(seed: int, purpose: str, *key: int) -> int:
    """One 63-bit integer seed for a purpose (``"update"``, ``"torch"``, ...) and sub-key."""
    return int(_rng(seed, purpose, *key).integers(2**63))


def env_seeds(seed: int, purpose: str, index: int, n: int) -> list[int]:
    """``n`` environment reset seeds for batch ``index`` (an iteration, or a pretraining round)."""
    return [int(s) for s in _rng(seed, purpose, index).integers(2**32, size=n)]
