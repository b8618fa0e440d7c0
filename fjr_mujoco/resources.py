"""The data the package ships: the models (``models/<robot>/scene.xml``), the robots table and the example specs
(``examples/``).

In the repository they sit at the top level (``models/``, ``examples/``); a built wheel carries them inside the
package as ``fjr_mujoco/models`` and ``fjr_mujoco/examples`` (``pyproject.toml`` maps the two folders in as
package data). :func:`shipped` finds them through the installed package first, so a wheel installed anywhere works
without the checkout; an editable install or a checkout on ``sys.path`` finds the top-level folders.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

KINDS = ("models", "examples")


def shipped(kind: str) -> Path:
    """The folder of the shipped ``kind`` ("models" or "examples")."""
    if kind not in KINDS:
        raise ValueError(f"shipped data '{kind}' is unknown; choose one of {', '.join(KINDS)}")
    inside = Path(str(files("fjr_mujoco").joinpath(kind)))
    if inside.is_dir():  # a wheel (or any non-editable install)
        return inside
    return Path(__file__).resolve().parents[1] / kind  # the repository's top-level folder
