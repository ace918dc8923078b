"""``python -m headstab_gym ...`` is the ``headstab`` command."""

import sys

from headstab_gym.cli import main

sys.exit(main())
