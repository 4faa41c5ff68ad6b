"""``python -m mujoco_rover`` is the ``mujoco-rover`` command."""

import sys

from .cli import main

sys.exit(main())
