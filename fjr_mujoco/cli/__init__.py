"""Command line: ``fjr run``, ``fjr models``, ``fjr sweep``, ``fjr compare``, ``fjr flexify``, ``fjr tune``,
``fjr cache``.

Exit codes: 0 success, 2 bad input (one-line message, no traceback; also a study in which nothing could run:
every sweep sample invalid, no compare pair run), 3 the simulation diverged (the partial result is kept), 130
interrupted.

Every output a command writes is checked before any work (:mod:`fjr_mujoco.atomic`'s probes: a parent that is a
file, a folder where a file goes, no write permission, a read-only file system), so a long run never fails at its
last write. MuJoCo's own warnings go to ``mujoco_warnings.log`` in the command's output folder (``fjr run``,
``fjr sweep``, ``fjr compare``) or to stderr, never to ``MUJOCO_LOG.TXT`` in the current folder.
"""

from __future__ import annotations

import argparse
import logging
import sys

from fjr_mujoco.cli import cache, compare, flexify, models, run, sweep, tune
from fjr_mujoco.cli.common import (  # noqa: F401  (re-exported: the package's public vocabulary)
    EXIT_DIVERGED,
    EXIT_INPUT,
    EXIT_INTERRUPTED,
    EXIT_OK,
    MUJOCO_WARNINGS_LOG,
    Parser,
    check_output_dir,
    mujoco_warning_handler,
    show_compile_notes,
)
from fjr_mujoco.cli.models import model_description  # noqa: F401
from fjr_mujoco.cli.run import run_spec_from_args  # noqa: F401
from fjr_mujoco.errors import FjrError

#: The commands, one module each (``add_parser(sub)``, ``cmd(args) -> exit code``), in ``fjr --help`` order.
COMMANDS = {"run": run, "models": models, "sweep": sweep, "compare": compare, "flexify": flexify, "cache": cache,
            "tune": tune}


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="fjr", description="MuJoCo testbed for adaptive tracking control of flexible-joint robots.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True

    for module in COMMANDS.values():
        module.add_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    import mujoco

    parser = build_parser()
    a = parser.parse_args(argv)
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(mujoco_warning_handler(a))
    compile_log = show_compile_notes()
    try:
        return COMMANDS[a.command].cmd(a)
    except FjrError as exc:
        print(f"fjr: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("fjr: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        mujoco.set_mju_user_warning(previous)
        logging.getLogger("fjr_mujoco.compile").removeHandler(compile_log)


if __name__ == "__main__":
    sys.exit(main())
