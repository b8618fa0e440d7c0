"""``python -m fjr_mujoco.cli``: the ``fjr`` command."""

import sys

from fjr_mujoco.cli import main

sys.exit(main())
