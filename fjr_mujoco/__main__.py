"""``python -m fjr_mujoco``: the ``fjr`` command (:func:`fjr_mujoco.cli.main`)."""

import sys

from fjr_mujoco.cli import main

sys.exit(main())
