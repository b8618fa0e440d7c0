import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from fjr_mujoco.robot import load_robot  # noqa: E402


@pytest.fixture(scope="module")
def single_link():
    return load_robot("single_link")
