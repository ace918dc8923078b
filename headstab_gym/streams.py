"""Terrain stream keys of the arena: training, checkpoint selection and scoring never share slopes.

Every slope sequence is the ChaCha8 stream ``(key, episode)`` (``headstab_gym._core``): a direct
MFPT estimate with seed ``key`` runs episode ``j`` on ``(key, j)``, and an env reset with seed
``key`` runs its episodes on ``(key, 0), (key, 1), ...``. The arena reserves disjoint key ranges:

- training: env ``i`` of a run seeded ``s`` uses key ``TRAINING_BASE + s * TRAINING_STRIDE + i``
  (``s < 2**20``, ``i < TRAINING_STRIDE``), all in ``[2**40, 2**41)``;
- checkpoint selection (the training's evaluation callback): ``SELECTION_SEED``;
- parameter search of the tuned PD (its objective): ``TUNING_SEED``;
- scoring (``headstab compare``, the leaderboard, the champion's numbers): ``LEADERBOARD_SEED``.

User-facing calls default to small seeds (``mfpt(..., seed=0)``), which lie below every reserved
range, so no published number reuses a training or selection slope.
"""

from __future__ import annotations

#: First key of the training range.
TRAINING_BASE: int = 1 << 40
#: Keys per training run (environments per run at most).
TRAINING_STRIDE: int = 1 << 16
#: Largest training run seed (exclusive).
MAX_TRAINING_SEED: int = 1 << 20
#: Key of the evaluation callback that selects checkpoints during training.
SELECTION_SEED: int = (1 << 41) + 1
#: Key of the tuned-PD search objective.
TUNING_SEED: int = (1 << 41) + 2
#: Key of every scored number (leaderboard, compare, champion).
LEADERBOARD_SEED: int = (1 << 41) + 3


def training_key(run_seed: int, env_index: int) -> int:
    """The terrain key of training env ``env_index`` in the run seeded ``run_seed``."""
    if not (0 <= int(run_seed) < MAX_TRAINING_SEED):
        raise ValueError(f"run seed must lie in [0, {MAX_TRAINING_SEED}), got {run_seed}")
    if not (0 <= int(env_index) < TRAINING_STRIDE):
        raise ValueError(f"env index must lie in [0, {TRAINING_STRIDE}), got {env_index}")
    return TRAINING_BASE + int(run_seed) * TRAINING_STRIDE + int(env_index)


def is_training_key(key: int) -> bool:
    """Whether ``key`` lies in the training range."""
    return TRAINING_BASE <= int(key) < TRAINING_BASE + MAX_TRAINING_SEED * TRAINING_STRIDE


__all__ = [
    "LEADERBOARD_SEED",
    "MAX_TRAINING_SEED",
    "SELECTION_SEED",
    "TRAINING_BASE",
    "TRAINING_STRIDE",
    "TUNING_SEED",
    "is_training_key",
    "training_key",
]
