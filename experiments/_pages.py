"""Shared by the experiment scripts that write a page under docs/results/: the commit stamp and the hand-written
reading a page keeps when its script rewrites it."""

from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
READING_TODO = "(to be written: the reading is hand-written and kept when the script rewrites the page)"


def commit() -> str:
    """Short commit of the worktree, with '+dirty' when tracked files differ from it."""
    sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT, capture_output=True,
                           text=True).stdout.strip()
    return sha.strip() + ("+dirty" if dirty else "")


def kept_reading(path: Path) -> str | None:
    """The hand-written "## Reading" section of an existing page (kept across rewrites), or None."""
    if not path.exists():
        return None
    text = path.read_text()
    if "\n## Reading\n" not in text:
        return None
    body = text.split("\n## Reading\n", 1)[1].strip()
    return None if not body or body == READING_TODO else body


def reading_section(path: Path) -> list[str]:
    """The lines of a page's "## Reading" section: the one it holds, else the placeholder."""
    return ["## Reading", "", kept_reading(path) or READING_TODO, ""]
