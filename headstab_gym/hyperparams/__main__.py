"""``python -m headstab_gym.hyperparams ALGO`` prints the path of ALGO's RL-Zoo3 file."""

import sys

from headstab_gym.hyperparams import path

print(path(sys.argv[1] if len(sys.argv) > 1 else "ppo"))
