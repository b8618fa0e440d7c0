"""What every command shares: the parser class (one-line errors, exit 2), the exit codes, option parsers, output
checks, MuJoCo's warnings routed to the output folder, the compile notes."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from fjr_mujoco.errors import ConfigError

EXIT_OK, EXIT_INPUT, EXIT_DIVERGED, EXIT_INTERRUPTED = 0, 2, 3, 130


def controller_names() -> tuple[str, ...]:
    from fjr_mujoco.run import CONTROLLERS
    return tuple(CONTROLLERS)


class Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit code 2
        self.exit(EXIT_INPUT, f"fjr: error: {message} (see 'fjr {self.prog.split()[-1]} --help')\n"
                  if " " in self.prog else f"fjr: error: {message} (see 'fjr --help')\n")


def torque_limit_arg(text: str) -> str | tuple[float, ...]:
    """--torque-limit rated | none | VALUE[,VALUE...] [N m] -> RunSpec.drive.torque_limit."""
    if text in ("rated", "none"):
        return text
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"--torque-limit '{text}': choose rated, none or VALUE[,VALUE...] [N m] (one value for "
                          "every motor or one per motor)") from None


def add_drive_options(p, *, default_rate: str) -> None:
    """--control-rate, --torque-limit and --actuator-delay, the same on run, sweep and compare (their defaults: the
    RunSpec's)."""
    p.add_argument("--control-rate", type=float, default=None, metavar="HZ",
                   help="control rate [Hz], separate from the physics step (zero-order hold; the period must be a "
                        f"whole number of physics steps; inf: every step); default: {default_rate}")
    p.add_argument("--torque-limit", type=torque_limit_arg, default=None, metavar="rated|none|VALUE[,VALUE...]",
                   help="motor torque limit enforced by MuJoCo: rated (default: the model's rating, see its "
                        "README), none, or values [N m] (one for every motor or one per motor)")
    p.add_argument("--actuator-delay", type=float, default=None, metavar="SECONDS",
                   help="every motor applies its command this late (MuJoCo's actuator delay); default "
                        f"{option_default('actuator_delay'):g}")


def run_options(a: argparse.Namespace) -> dict:
    """The run options (:data:`fjr_mujoco.run.RUN_OPTIONS`) a command's parsed arguments give: every option the
    command has, left out where it was not given (None), so that its default is the RunSpec's, defined once there
    (an option's ``default=`` in argparse stays None). Pairs of numbers (--design-box, --theta-bounds) as tuples."""
    from fjr_mujoco.run import RUN_OPTIONS
    out = {}
    for name in RUN_OPTIONS:
        if name == "gain":  # --gain NAME=VALUE texts (and a gains file): the command's to read
            continue
        value = getattr(a, name, None)
        if value is None:
            continue
        out[name] = tuple(value) if isinstance(value, list) else value
    return out


def option_default(name: str):
    """The default of run option ``name`` (:data:`fjr_mujoco.run.RUN_OPTIONS`), read from the spec dataclasses (for
    the help texts: the default is defined there, once)."""
    from fjr_mujoco.run import RUN_OPTIONS, RunSpec
    value = RunSpec(model="")
    for key in RUN_OPTIONS[name][0]:
        value = getattr(value, key)
    return value


def run_spec_from_args(a: argparse.Namespace, **options):
    """The :class:`~fjr_mujoco.run.RunSpec` a command's arguments describe (:func:`run_options`), ``options``
    (what the command decides itself: the gains of --gain and --gains-file, ...) replacing them; the namespace
    stops here. Used by fjr run, sweep, tune (and compare's drive options)."""
    from fjr_mujoco.run import RunSpec
    given = run_options(a) | options
    return RunSpec.from_options(given.pop("model"), **given)


RATE_DEFAULT = ("the model's published rate (panda_flex: Franka's 1 kHz), else 1 kHz on arms, else every physics "
                 "step (the single link, as in the paper)")


def gain_pairs(items: list[str]) -> dict[str, float]:
    out = {}
    for it in items:
        key, sep, val = it.partition("=")
        if not sep:
            raise ConfigError(f"--gain expects NAME=VALUE, got '{it}'")
        try:
            out[key.strip()] = float(val)
        except ValueError:
            raise ConfigError(f"--gain {key}: value must be a number, got '{val}'") from None
    return out


def once(items, what: str, key=None) -> tuple:
    """``items`` in order with repeats dropped (said once on stdout): a name given twice runs once."""
    seen, out, twice = set(), [], []
    for it in items:
        k = it if key is None else key(it)
        if k in seen:
            twice.append(it)
            continue
        seen.add(k)
        out.append(it)
    if twice:
        print(f"fjr: {what}(s) named more than once, run once: {', '.join(dict.fromkeys(map(str, twice)))}")
    return tuple(out)


def check_output_dir(out: Path, *, files: tuple[str, ...] = ()) -> None:
    """Refuse, before any simulation, an output folder that cannot be created or written, or in which one of
    ``files`` is a folder (:func:`fjr_mujoco.atomic.check_dir_target`; creates nothing)."""
    from fjr_mujoco.atomic import check_dir_target
    check_dir_target(out, what="--out", files=files)


def per_joint_arg(text: str, option: str) -> float | list[float]:
    """One number, or a comma list (one per flexible joint, checked against the joints by flexify)."""
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise ConfigError(f"--{option}: expected a number or a comma list of numbers, got '{text}'") from None
    return vals[0] if len(vals) == 1 else vals


def name_list(items: list[str] | None) -> list[str] | None:
    if items is None:
        return None
    return [x.strip() for it in items for x in it.split(",") if x.strip()]


def no_models_reason() -> str:
    import os

    from fjr_mujoco.robot import MODELS_DIR
    where = f"{MODELS_DIR}" + (" (FJR_MODELS_DIR)" if "FJR_MODELS_DIR" in os.environ else "")
    if not MODELS_DIR.exists():
        return f"the models folder {where} does not exist; set FJR_MODELS_DIR to a folder of models/<name>/scene.xml"
    if not MODELS_DIR.is_dir():
        return f"the models folder {where} is a file, not a folder; set FJR_MODELS_DIR to a folder of models"
    return f"the models folder {where} holds no model (no <name>/scene.xml)"


def load_study_spec(path: str):
    """A study's spec (:func:`fjr_mujoco.sweep.load_spec`), refused when it has no parameters: every sample would be
    the same nominal run."""
    from fjr_mujoco.sweep import load_spec
    spec = load_spec(path)
    if not spec.parameters:
        raise ConfigError(f"spec {path} has no [parameters]: every sample would be the same nominal run; add "
                          "parameters (see examples/specs/) or use 'fjr run' for the nominal run")
    return spec


MUJOCO_WARNINGS_LOG = "mujoco_warnings.log"


def mujoco_warning_handler(a: argparse.Namespace):
    """A ``mju_user_warning`` handler: MuJoCo's default appends every warning to ``MUJOCO_LOG.TXT`` in the current
    folder, wherever the user runs from. This one appends them to ``mujoco_warnings.log`` in the command's output
    folder (created when the first warning comes; sweep workers, forked, inherit it) or prints them to stderr."""
    log = Path(a.out) / MUJOCO_WARNINGS_LOG if a.command in ("run", "sweep", "compare") else None

    def handler(msg: str) -> None:
        line = " ".join(str(msg).split())
        if log is not None:
            try:
                log.parent.mkdir(parents=True, exist_ok=True)
                with open(log, "a", encoding="utf-8") as f:  # a log grows line by line: appended, not atomic
                    f.write(line + "\n")
                return
            except OSError:
                pass
        print(f"fjr: MuJoCo warning: {line}", file=sys.stderr)

    return handler


def show_compile_notes() -> logging.Handler:
    """What the compiled loop compiles, and how long it takes, as notes on stdout for the command's duration
    (a first run in an empty compile cache compiles for 10-40 s: the user is told)."""
    handler = logging.StreamHandler(sys.stdout)
    handler.setFormatter(logging.Formatter("fjr: note: %(message)s"))
    log = logging.getLogger("fjr_mujoco.compile")
    log.setLevel(logging.INFO)
    log.addHandler(handler)
    return handler
