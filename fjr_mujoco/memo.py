"""An on-disk memo for the costly, deterministic parts of a run's set-up (the bound design, the link modes), and
the cache folder every cached artefact of the package lives in.

A value is stored under a key hashed from what it was computed from (the compiled model, every argument) and from
:func:`code_digest` (every source file of the package and the versions of the numerical libraries), so an edit to
any source or an upgrade is never served stale. The folder is ``FJR_CACHE_DIR`` (default ``~/.cache/fjr_mujoco``),
subfolder ``setup``; ``fjr cache info|clear`` covers it. An absent, damaged or unreadable entry is computed again
(and rewritten); an unwritable folder costs the next process the computation, nothing else. Values are pickled:
the folder is the user's own, never shared input.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")
_PACKAGE = Path(__file__).parent
SUBFOLDER = "setup"


def cache_dir() -> Path:
    """The cache folder: ``FJR_CACHE_DIR`` or ``~/.cache/fjr_mujoco``."""
    return Path(os.environ.get("FJR_CACHE_DIR") or Path.home() / ".cache" / "fjr_mujoco")


def sources_digest(root: Path, versions: tuple[str, ...]) -> str:
    """SHA-256 over every ``*.py`` file under ``root`` (path and bytes, in path order) and ``versions``."""
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    for v in versions:
        h.update(str(v).encode() + b"\0")
    return h.hexdigest()


@cache
def code_digest() -> str:
    """:func:`sources_digest` of the whole package and the versions of numpy, scipy, Pinocchio and MuJoCo: what a
    set-up value may depend on."""
    import mujoco
    import numpy
    return sources_digest(_PACKAGE, (numpy.__version__, installed_version("scipy"),
                                     installed_version("pin", "pinocchio"), mujoco.__version__))


def installed_version(dist: str, module: str | None = None) -> str:
    """The installed version of distribution ``dist`` from its metadata (importing Pinocchio or SciPy only for their
    version would cost a command that needs neither), else ``module.__version__``."""
    from importlib import import_module, metadata
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return import_module(module or dist).__version__


def model_digest(model) -> str:
    """SHA-256 of a compiled ``mujoco.MjModel`` (every number MuJoCo simulates, via ``mj_saveModel``)."""
    import mujoco
    import numpy as np
    buf = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buf)
    return hashlib.sha256(buf.tobytes()).hexdigest()


def robot_ident(robot) -> dict:
    """What a set-up computation reads of a :class:`~fjr_mujoco.robot.RobotModel`: its compiled model, its source
    (kept in the results) and the joint and drive indices and values the robot derived from it."""
    return {"model": model_digest(robot.model), "source": str(robot.source),
            **{k: [float(x) for x in getattr(robot, k)] for k in ("link_dof", "rotor_dof", "stiffness",
                                                                     "rotor_inertia")}}


def memo(kind: str, ident: dict, compute: Callable[[], T]) -> T:
    """``compute()``, stored on disk under ``kind`` and a key of ``ident`` (JSON-able: numbers, strings, lists) and
    :func:`code_digest`, and read from there by later calls with the same key."""
    from fjr_mujoco.atomic import write_bytes
    text = json.dumps(ident, sort_keys=True, default=repr)
    key = hashlib.sha256((text + "\0" + code_digest()).encode()).hexdigest()[:32]
    path = cache_dir() / SUBFOLDER / kind / f"{key}.pkl"
    try:
        with open(path, "rb") as f:
            return pickle.load(f)
    except Exception:  # absent, damaged or from elsewhere: compute again (the value is deterministic)
        pass
    value = compute()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes(path, pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL))
    except OSError:
        pass
    return value
