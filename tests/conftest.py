import os
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
# The tests' own compile cache, reused between test runs and never the user's (~/.cache/fjr_mujoco or their
# FJR_CACHE_DIR): FJR_TEST_CACHE_DIR, else .pytest_cache/fjr_compile in the checkout. CLI tests run in
# subprocesses inherit it.
os.environ["FJR_CACHE_DIR"] = os.environ.get("FJR_TEST_CACHE_DIR") or str(
    Path(__file__).resolve().parents[1] / ".pytest_cache" / "fjr_compile")

from fjr_mujoco.robot import load_robot  # noqa: E402


@pytest.fixture(scope="module")
def single_link():
    return load_robot("single_link")
