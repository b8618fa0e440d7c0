"""Exception tree of fjr_mujoco.

Every error the package raises on bad input derives from :class:`FjrError`, and also from the builtin
exception a caller would expect (``ValueError`` for bad values, ``FileNotFoundError`` for missing files), so
``except ValueError`` keeps working. Messages name the file, element or parameter and what was expected.
"""

from __future__ import annotations


class FjrError(Exception):
    """Root of all fjr_mujoco errors."""


class ModelError(FjrError, ValueError):
    """An MJCF model cannot be loaded or is not a valid flexible-joint robot."""


class ModelNotFoundError(ModelError, FileNotFoundError):
    """Neither a model name under ``models/`` nor an existing file."""


class ConventionError(ModelError):
    """The MJCF breaks the flexible-joint convention (see ``models/README.md``)."""


class GainError(FjrError, ValueError):
    """A controller gain or option is out of range."""


class ConfigError(FjrError, ValueError):
    """A configuration value (case, reference, perturbation spec, option) is invalid."""


class OutputError(ConfigError):
    """An output path cannot be written: a file where a folder is needed (or the reverse), a folder without write
    permission or on a read-only file system, or a file the command did not write and would replace. Raised before
    any work, naming the path and the reason."""


class SimulationError(FjrError, RuntimeError):
    """The simulation cannot be run as asked (e.g. time step too large for the model)."""


class RenderError(FjrError, RuntimeError):
    """A video cannot be rendered or encoded (no OpenGL backend, no video encoder)."""


def run_script(main, prog: str, *args) -> int:
    """Run an experiment script's ``main(*args)`` as a command: bad input (any :class:`FjrError`) gives one
    line ``prog: error: ...`` on stderr and exit status 2 instead of a traceback; Ctrl-C gives status 130.
    Returns main's status (None counts as 0)."""
    import sys
    try:
        rc = main(*args)
    except FjrError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    return 0 if rc is None else int(rc)
