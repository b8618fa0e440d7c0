"""``fjr models``: the shipped models, each with its joints and the first line of its README."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fjr_mujoco.cli.common import EXIT_INPUT, EXIT_OK, no_models_reason
from fjr_mujoco.errors import ConfigError, FjrError


def add_parser(sub) -> None:
    sub.add_parser("models", help="list the shipped models")


def model_description(readme: Path) -> str:
    """The first sentence of a model README's first paragraph (after the title), or '' without a README."""
    if not readme.is_file():
        return ""
    paras = [p for p in readme.read_text().split("\n\n") if p.strip() and not p.lstrip().startswith("#")]
    if not paras:
        return ""
    import re
    text = " ".join(paras[0].replace("**", "").replace("`", "").split())
    m = re.search(r"\.\s+(?=[A-Z])", text)  # a sentence end ("Sec. 5" is not one)
    text = text if m is None else text[:m.start() + 1]
    return text if len(text) <= 110 else text[:text.rfind(" ", 0, 106)] + " ..."


def cmd(a: argparse.Namespace) -> int:
    from fjr_mujoco.robot import MODELS_DIR, load_robot
    if not MODELS_DIR.is_dir():
        raise ConfigError(no_models_reason())
    print(f"models in {MODELS_DIR} (name, flexible joints, description from its README.md):")
    broken = []
    folders = sorted(p for p in MODELS_DIR.iterdir() if p.is_dir() and not p.name.startswith((".", "_")))
    for folder in folders:
        nm = folder.name
        if not (folder / "scene.xml").is_file():
            why = "no scene.xml"
        else:
            try:
                robot = load_robot(folder / "scene.xml")
            except FjrError as exc:
                why = " ".join(str(exc).split())
            else:
                print(f"  {nm:<16} n = {robot.n}  {model_description(folder / 'README.md')}")
                continue
        broken.append((nm, why))
        print(f"  {nm:<16} NOT LOADABLE: {why}")
    if not folders:
        raise ConfigError(no_models_reason())
    if broken:
        print(f"fjr: error: {len(broken)} of the {len(folders)} folders in {MODELS_DIR} are not loadable models: "
              + "; ".join(f"{nm} ({why[:120]})" for nm, why in broken), file=sys.stderr)
        return EXIT_INPUT
    return EXIT_OK


# ---- fjr flexify (self-contained) -------------------------------------------------------------------------
