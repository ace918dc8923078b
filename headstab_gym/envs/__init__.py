"""Gymnasium environments (one per file)."""

from headstab_gym.envs.walker import HeadStabWalkerEnv

__all__ = ["HeadStabWalkerEnv"]
