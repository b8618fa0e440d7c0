"""The package installs: a wheel built from the checkout and installed into a folder of its own, run from another
directory, finds its models, robots table and example specs through the package (not the source tree)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(site folder, working folder): the wheel installed with --target (no dependencies: those of this
    environment are used), and an empty folder to run from."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"  # a copy: setuptools builds in the source folder (build/, *.egg-info), never in the checkout
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    for name in ("fjr_mujoco", "models", "examples"):
        shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                            "-w", str(tmp / "dist"), str(src)], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr[-2000:]
    (wheel,) = (tmp / "dist").glob("fjr_mujoco-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "fjr_mujoco/models/single_link/scene.xml" in names and "fjr_mujoco/examples/robots.toml" in names
    # every module of the checkout's package is in the wheel (a subpackage missing from pyproject's list would
    # otherwise be found through an editable install of the checkout and hide the packaging bug)
    checkout = {p.relative_to(ROOT).as_posix() for p in (ROOT / "fjr_mujoco").rglob("*.py")}
    assert checkout - set(names) == set()
    site = tmp / "site"
    inst = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site),
                           str(wheel)], capture_output=True, text=True)
    assert inst.returncode == 0, inst.stderr[-2000:]
    work = tmp / "elsewhere"
    work.mkdir()
    return site, work


def fjr(installed, *args):
    site, work = installed
    env = {**os.environ, "PYTHONPATH": str(site), "MUJOCO_GL": "egl"}
    env.pop("FJR_MODELS_DIR", None)
    code = ("import sys; sys.meta_path[:] = [f for f in sys.meta_path "  # no editable install of the checkout
            "if not getattr(f, '__module__', '').startswith('__editable__')]; "
            "import fjr_mujoco; from fjr_mujoco.cli import main; "
            "print('package:', fjr_mujoco.__file__); sys.exit(main(sys.argv[1:]))")
    return subprocess.run([sys.executable, "-c", code, *args], cwd=work, env=env, capture_output=True, text=True,
                          timeout=300)


def test_installed_wheel_is_the_one_imported(installed):
    r = fjr(installed, "models")
    assert r.returncode == 0, r.stderr
    assert f"package: {installed[0]}" in r.stdout  # not the checkout
    for name in ("single_link", "two_link_paper", "panda_flex"):
        assert f"  {name}" in r.stdout


def test_installed_wheel_runs_the_single_link(installed):
    r = fjr(installed, "run", "single_link", "--duration", "0.05", "--backend", "python", "--out",
            str(installed[1] / "run"))
    assert r.returncode == 0, r.stderr
    assert (installed[1] / "run" / "metrics.json").is_file()


def test_installed_wheel_flexifies_a_robot_package_arm(installed):
    import importlib.metadata
    try:
        importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - it is in the test extra
        pytest.skip("example-robot-data is not installed (pip install 'fjr_mujoco[test]')")
    out = installed[1] / "ur5_flex" / "ur5_flex.xml"
    r = fjr(installed, "flexify", "--robot", "ur5", str(out))
    assert r.returncode == 0, r.stderr
    assert out.is_file()
