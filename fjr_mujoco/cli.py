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
from pathlib import Path

import numpy as np

from fjr_mujoco import tune_cli
from fjr_mujoco.errors import ConfigError, FjrError

EXIT_OK, EXIT_INPUT, EXIT_DIVERGED, EXIT_INTERRUPTED = 0, 2, 3, 130


def _controllers() -> tuple[str, ...]:
    from fjr_mujoco.run import CONTROLLERS
    return tuple(CONTROLLERS)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit code 2
        self.exit(EXIT_INPUT, f"fjr: error: {message} (see 'fjr {self.prog.split()[-1]} --help')\n"
                  if " " in self.prog else f"fjr: error: {message} (see 'fjr --help')\n")


def torque_limit_arg(text: str) -> str | tuple[float, ...]:
    """--torque-limit rated | none | VALUE[,VALUE...] [N m] -> RunSpec.torque_limit."""
    if text in ("rated", "none"):
        return text
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"--torque-limit '{text}': choose rated, none or VALUE[,VALUE...] [N m] (one value for "
                          "every motor or one per motor)") from None


def _add_drive_options(p, *, default_rate: str) -> None:
    """--control-rate and --torque-limit, the same on run, sweep and compare."""
    p.add_argument("--control-rate", type=float, default=None, metavar="HZ",
                   help="control rate [Hz], separate from the physics step (zero-order hold; the period must be a "
                        f"whole number of physics steps; inf: every step); default: {default_rate}")
    p.add_argument("--torque-limit", type=torque_limit_arg, default="rated", metavar="rated|none|VALUE[,VALUE...]",
                   help="motor torque limit enforced by MuJoCo: rated (default: the model's rating, see its "
                        "README), none, or values [N m] (one for every motor or one per motor)")


_RATE_DEFAULT = ("the model's published rate (panda_flex: Franka's 1 kHz), else 1 kHz on arms, else every physics "
                 "step (the single link, as in the paper)")


def _gain_pairs(items: list[str]) -> dict[str, float]:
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


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="fjr", description="MuJoCo testbed for adaptive tracking control of flexible-joint robots.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    r = sub.add_parser("run", help="simulate one closed-loop run", description=(
        "Simulate MODEL (a name under models/ or a path to an MJCF file) under a controller and write "
        "DIR/result.npz, DIR/metrics.json and DIR/tracking.png."))
    r.add_argument("model", help="model name (see 'fjr models') or path to an MJCF file")
    r.add_argument("--controller", default="dsc", help=f"controller: {', '.join(_controllers())} (default dsc)")
    r.add_argument("--case", default=None, help="the paper's single-link case a or b (single-link models only)")
    r.add_argument("--duration", type=float, default=20.0, help="simulated time [s] (default 20)")
    r.add_argument("--dt", type=float, default=None, help="physics time step [s] (default: the model's)")
    r.add_argument("--control-every", type=int, default=None,
                   help="control period as a whole number of physics steps (instead of --control-rate)")
    _add_drive_options(r, default_rate=_RATE_DEFAULT)
    r.add_argument("--initial", default=None,
                   help="initial state: reference, rest or consistent (the rest state the controller holds); "
                        "default: consistent with --gains suggested (whose fast rotor stage turns the reference "
                        "state's rotor mismatch into a torque burst), else reference")
    from fjr_mujoco.run import GAIN_CHOICES
    r.add_argument("--gains", default=None, choices=GAIN_CHOICES,
                   help="dsc gains: printed (the paper's Sec. 5 values) or suggested (fjr_mujoco.tuning, scaled to the "
                        "model; also lowers dt to what the rule needs); backstepping: printed or suggested "
                        "(tuning.suggest_backstepping at the run's dt); default: printed with --case or on a "
                        "single-joint model (the paper's setting), else suggested")
    r.add_argument("--filter-init", default="eq37", help="DSC filter initial values: eq37 (default) or printed")
    r.add_argument("--theta-bounds", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="project theta-hat onto [LO, HI] (a robustification, not the printed law)")
    r.add_argument("--law", default="corrected",
                   help="backstepping: corrected (default), printed, knownB (B = J known; not Assumption 2)")
    r.add_argument("--dsc-law", default=None,
                   help="DSC first virtual control: printed (eq. 41), feedforward, scaled or feedforward_scaled "
                        "(derived variants, docs/theory/derivations.md, gains from their rule at the run's dt); "
                        "default: "
                        "printed on one joint or with --case, feedforward_scaled on arms")
    r.add_argument("--x3-law", default=None,
                   help="backstepping first virtual control: printed (eq. 19), feedforward, scaled or "
                        "feedforward_scaled (the DSC variants' derivation for Theorem 1, docs/theory/derivations.md; "
                        "gains "
                        "from tuning.suggest_backstepping at the run's dt); default: printed on one joint or with "
                        "--case, feedforward_scaled on arms")
    r.add_argument("--link-weight", default="per-joint",
                   help="scaled DSC and backstepping variants: per-joint (default) or scalar link weight")
    r.add_argument("--cancel-a2", action="store_true",
                   help="backstepping: cancel the known part A2 of x3*' in x4* instead of dominating it (departure)")
    r.add_argument("--bounds", default=None,
                   help="with --case: printed (the paper's phi, default) or assumption3 (phi covering f1, f2); "
                        "otherwise: design (default: designed from Pinocchio's M, C, h) or paper (the paper's "
                        "single-link phi)")
    r.add_argument("--design-box", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="design the bounds (and the rule's gains) on joint angles in [LO, HI] rad, the workspace "
                        "the run visits, instead of the whole joint ranges (three_link: dt 1.7e-6 s instead of "
                        "3.4e-7 s for [-1, 1])")
    r.add_argument("--gain", action="append", default=[], metavar="NAME=VALUE",
                   help="override a gain, e.g. --gain c1=2 --gain delta1=0.01")
    tune_cli.add_gains_file_argument(r)
    r.add_argument("--transient", type=float, default=None,
                   help="metrics window starts here [s] (default min(5, duration / 4))")
    r.add_argument("--out", default="runs/latest",
                   help="output folder (default runs/latest; a previous run there is replaced, and said so)")
    r.add_argument("--allow-large-dt", action="store_true", help="run even if dt is too large for the springs")
    r.add_argument("--max-steps", type=float, default=2e7,
                   help="refuse runs of more physics steps than this (default 2e7, about 20-60 min)")
    r.add_argument("--record-every", type=int, default=None, metavar="N",
                   help="keep one record row every N physics steps (default: 1, or as many as keep the record "
                        "under 1e6 rows); the divergence test still runs every step")
    r.add_argument("--record-rate", type=float, default=None, metavar="HZ",
                   help="keep about HZ record rows per simulated second (instead of --record-every): the record's "
                        "size then does not depend on dt")
    r.add_argument("--backend", default="auto",
                   help="auto (default: the compiled loop when it supports the run, else Python; said in the output), "
                        "python (the readable reference loop) or compiled (refused with the reason when it cannot)")
    r.add_argument("--check-dt", type=float, nargs="?", const=0.5, default=None, metavar="FACTOR",
                   help="also rerun the same controller at dt * FACTOR (default 0.5) and report whether q1 changed "
                        "by more than --check-dt-tol, twice: with the control period held (metrics.json "
                        "'dt_check': is the simulation converged?) and refined with the step ('control_rate_check': "
                        "how far is the sampled law from its continuous form?); a divergence is never 'converged'")
    r.add_argument("--check-dt-tol", type=float, default=None, metavar="RAD",
                   help="tolerance of --check-dt on q1 [rad] (default 1e-3)")
    v = r.add_argument_group("video (needs PyAV, the 'video' extra; headless: MUJOCO_GL=egl)")
    v.add_argument("--video", default=None, metavar="FILE.mp4", help="also render the run to this MP4 file")
    v.add_argument("--fps", type=float, default=30.0, help="video frames per second (default 30)")
    v.add_argument("--width", type=int, default=640, help="video width [px] (default 640)")
    v.add_argument("--height", type=int, default=480, help="video height [px] (default 480)")
    v.add_argument("--camera", default=None, metavar="NAME",
                   help="model camera (default: 'front' if the model has it, else a free camera)")

    sub.add_parser("models", help="list the shipped models")
    _add_sweep_parser(sub)
    _add_compare_parser(sub)
    _add_flexify_parser(sub)
    _add_cache_parser(sub)
    tune_cli.add_tune_parser(sub)
    return p


def _add_cache_parser(sub) -> None:
    c = sub.add_parser("cache", help="show or empty the compile cache", description=(
        "The compiled loop's generated modules and numba's compiled code live in FJR_CACHE_DIR (default "
        "~/.cache/fjr_mujoco). 'info' shows what is there; 'clear' removes it (the next compiled run compiles "
        "again)."))
    c.add_argument("action", choices=("info", "clear"), help="info or clear")


def _cmd_cache(a: argparse.Namespace) -> int:
    from fjr_mujoco.compiled.codegen import cache_info, clear_cache
    if a.action == "clear":
        freed = clear_cache()
        print(f"cleared the compile cache {cache_info()['folder']} ({freed / 1e6:.1f} MB)")
        return EXIT_OK
    info = cache_info()
    print(f"compile cache: {info['folder']}" + ("" if info["exists"] else " (not created yet)"))
    for sub, row in info["subfolders"].items():
        print(f"  {sub:10s} {row['modules']:4d} generated modules ({row['damaged']} damaged), "
              f"{row['numba_files']:4d} numba files, {row['bytes'] / 1e6:7.1f} MB")
    return EXIT_OK


def _add_sweep_parser(sub) -> None:
    s = sub.add_parser("sweep", help="Monte Carlo / gain study over a perturbation spec", description=(
        "Run --samples samples of SPEC (TOML, see fjr_mujoco/sweep.py) on MODEL, resumably, and write "
        "DIR/table.csv, DIR/summary.json, DIR/figures/. Re-running the same command resumes."))
    s.add_argument("spec", help="perturbation spec (TOML)")
    s.add_argument("--model", required=True, help="model name (see 'fjr models') or path to an MJCF file")
    s.add_argument("--controller", default="dsc", help=f"controller: {', '.join(_controllers())} (default dsc)")
    s.add_argument("--samples", type=int, default=100, help="number of samples (default 100)")
    s.add_argument("--seed", type=int, default=0, help="seed; sample i uses default_rng([seed, i]) (default 0)")
    s.add_argument("--out", default="runs/sweep", help="output folder (default runs/sweep)")
    s.add_argument("--workers", type=int, default=None, help="local worker processes (default: all cores)")
    s.add_argument("--duration", type=float, default=20.0, help="simulated time per sample [s] (default 20)")
    s.add_argument("--initial", default=None,
                   help="initial state: reference, rest or consistent (default: as fjr run, see 'fjr run --help')")
    s.add_argument("--transient", type=float, default=None,
                   help="metrics window starts here [s] (default min(5, duration / 4), as fjr run)")
    s.add_argument("--theta-bounds", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="project theta-hat onto [LO, HI] (a robustification, not the printed law)")
    s.add_argument("--bounds", default="design",
                   help="controller bounds, designed once on the nominal model: design (default) or paper "
                        "(the paper's single-link phi0, phi1, phi2)")
    s.add_argument("--gains", default=None,
                   help="the printed DSC law's gains: printed (the paper's) or suggested (its rule on the nominal "
                        "design, with the time step it needs); default: as fjr run (the paper's on one joint, the "
                        "derived variant's own rule on arms)")
    s.add_argument("--design-box", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="design the nominal bounds (and suggested gains) on joint angles in [LO, HI] rad")
    s.add_argument("--dsc-law", default=None,
                   help="DSC law (printed, feedforward, scaled, feedforward_scaled; default as fjr run): the "
                        "variants take their gains from their own rule, see 'fjr run --help'")
    s.add_argument("--x3-law", default=None,
                   help="backstepping first virtual control (printed, feedforward, scaled, feedforward_scaled; "
                        "default as fjr run), see 'fjr run --help'")
    _add_drive_options(s, default_rate=_RATE_DEFAULT)
    s.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask distributed scheduler address (e.g. tcp://host:8786) instead of local processes")
    s.add_argument("--batch", type=int, default=16, metavar="N",
                   help="samples per worker task, stepped together by mujoco.batch when their runs compile "
                        "(default 16; 1: one at a time); the results are the same")
    s.add_argument("--no-figures", action="store_true", help="skip the figures")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")


def _add_compare_parser(sub) -> None:
    c = sub.add_parser("compare", help="controllers x models x {nominal, perturbed}: a table, a CSV and a figure",
                       description=(
        "Run every controller on every model with its defaults (each at the time step it needs), optionally under a "
        "perturbation sweep, and write DIR/table.md, DIR/table.csv (byte-reproducible), DIR/timings.csv (the "
        "wall-clock compute times), DIR/compare.png and every run under DIR/runs/. A pair that cannot run is listed "
        "with the reason; when none can, the command fails (exit 2)."))
    c.add_argument("--models", nargs="+", default=None, metavar="MODEL",
                   help="models (names or MJCF paths; default: every shipped model)")
    c.add_argument("--controllers", nargs="+", default=None, metavar="NAME",
                   help="controllers (default: all: " + ", ".join(_controllers()) + ")")
    c.add_argument("--duration", type=float, default=10.0, help="simulated time of every run [s] (default 10)")
    c.add_argument("--spec", default=None, help="perturbation spec (TOML) for the perturbed columns")
    c.add_argument("--samples", type=int, default=8, help="samples of --spec per pair (default 8)")
    c.add_argument("--seed", type=int, default=0, help="seed of the perturbation samples (default 0)")
    c.add_argument("--max-steps", type=float, default=2e7,
                   help="pairs needing more physics steps than this are listed as not run (default 2e7)")
    c.add_argument("--workers", type=int, default=None, help="worker processes of the sweeps (default: all cores)")
    c.add_argument("--out", default="runs/compare", help="output folder (default runs/compare)")
    _add_drive_options(c, default_rate=_RATE_DEFAULT)


def _cmd_compare(a: argparse.Namespace) -> int:
    from fjr_mujoco.compare import CompareConfig, run_compare
    from fjr_mujoco.robot import available_models, resolve_model_path
    from fjr_mujoco.run import CONTROLLERS

    models = _once(a.models or available_models(), "model", key=lambda m: str(resolve_model_path(m)))
    if not models:
        raise ConfigError(_no_models_reason())
    controllers = _once(a.controllers or CONTROLLERS, "controller")
    for c in controllers:
        if c not in CONTROLLERS:
            raise ConfigError(f"controller '{c}' is unknown; choose from {', '.join(CONTROLLERS)}")
    if a.spec is not None:
        _load_study_spec(a.spec)
    if a.samples < 1:
        raise ConfigError(f"--samples must be >= 1, got {a.samples}")
    if not (np.isfinite(a.duration) and a.duration > 0):
        raise ConfigError(f"--duration must be > 0 s and finite, got {a.duration}")
    if not a.max_steps > 0:
        raise ConfigError(f"--max-steps must be > 0, got {a.max_steps}")
    if a.workers is not None and a.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {a.workers}")
    out = Path(a.out)
    cfg = CompareConfig(models=models, controllers=controllers, duration=a.duration, spec=a.spec, samples=a.samples,
                        seed=a.seed, max_steps=a.max_steps, workers=a.workers, control_rate=a.control_rate,
                        torque_limit=a.torque_limit)
    from fjr_mujoco.compare import OUTPUT_FILES
    check_output_dir(out, files=OUTPUT_FILES)
    rows = run_compare(cfg, out)
    ok = sum(r["status"] == "ok" for r in rows)
    print(f"fjr compare: {len(rows)} pairs, {ok} ran to the end; wrote {out / 'table.md'}, {out / 'table.csv'}, "
          f"{out / 'timings.csv'}, {out / 'compare.png'}")
    if all(r["status"] == "not run" for r in rows):
        first = rows[0]
        print(f"fjr: error: none of the {len(rows)} pair(s) could run (first: {first['model']} / "
              f"{first['controller']}: {first['note']}); {out / 'table.md'} gives each reason", file=sys.stderr)
        return EXIT_INPUT
    return EXIT_OK


def _once(items, what: str, key=None) -> tuple:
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


def _no_models_reason() -> str:
    import os

    from fjr_mujoco.robot import MODELS_DIR
    where = f"{MODELS_DIR}" + (" (FJR_MODELS_DIR)" if "FJR_MODELS_DIR" in os.environ else "")
    if not MODELS_DIR.exists():
        return f"the models folder {where} does not exist; set FJR_MODELS_DIR to a folder of models/<name>/scene.xml"
    if not MODELS_DIR.is_dir():
        return f"the models folder {where} is a file, not a folder; set FJR_MODELS_DIR to a folder of models"
    return f"the models folder {where} holds no model (no <name>/scene.xml)"


def _load_study_spec(path: str):
    """A study's spec (:func:`fjr_mujoco.sweep.load_spec`), refused when it has no parameters: every sample would be
    the same nominal run."""
    from fjr_mujoco.sweep import load_spec
    spec = load_spec(path)
    if not spec.parameters:
        raise ConfigError(f"spec {path} has no [parameters]: every sample would be the same nominal run; add "
                          "parameters (see examples/specs/) or use 'fjr run' for the nominal run")
    return spec


def _cmd_sweep(a: argparse.Namespace) -> int:
    from fjr_mujoco.sweep import SweepConfig, run_sweep

    if a.workers is not None and a.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {a.workers}")
    from fjr_mujoco.sweep.runner import OUTPUT_FILES, check_seed
    check_seed(a.seed)
    check_output_dir(Path(a.out), files=OUTPUT_FILES)
    spec = _load_study_spec(a.spec)
    # the run's settings (controller, bounds, gains, design box ...) are checked by the run builder
    # (fjr_mujoco.run.RunSpec), before anything is written
    cfg = SweepConfig(model=a.model, spec=spec, seed=a.seed, controller=a.controller,
                      duration=a.duration, initial=a.initial, transient=a.transient,
                      theta_bounds=tuple(a.theta_bounds) if a.theta_bounds else None, bounds=a.bounds,
                      gains=a.gains,
                      design_box=tuple(a.design_box) if a.design_box else None, dsc_law=a.dsc_law,
                      x3_law=a.x3_law, control_rate=a.control_rate, torque_limit=a.torque_limit)
    s = run_sweep(cfg, a.samples, a.out, workers=a.workers, scheduler=a.scheduler, progress=not a.no_progress,
                  figures=not a.no_figures, batch=a.batch)
    err = s["max_abs_error_total"] or {}
    print(f"fjr sweep: {s['samples']} samples: {s['ok']} ok, {s['diverged']} diverged, {s['invalid']} invalid "
          f"(success rate {s['success_rate']:.3g}); median max|z1| = {err.get('p50', float('nan')):.4g} rad, "
          f"worst {err.get('max', float('nan')):.4g} rad")
    print(f"  wrote {Path(a.out) / 'table.csv'}, {Path(a.out) / 'summary.json'}, {Path(a.out) / 'figures'}")
    if s["invalid"] == s["samples"]:
        first = " ".join(str((s.get("invalid_examples") or ["?"])[0]).split())
        print(f"fjr: error: every one of the {s['samples']} samples is invalid (first: {first})", file=sys.stderr)
        return EXIT_INPUT
    return EXIT_OK


def run_spec_from_args(a: argparse.Namespace):
    """The :class:`~fjr_mujoco.run.RunSpec` described by ``fjr run``'s arguments (the namespace stops here)."""
    from fjr_mujoco.run import RunSpec
    return RunSpec(model=a.model, controller=a.controller, case=a.case, duration=a.duration, dt=a.dt,
                   control_every=a.control_every, control_rate=a.control_rate, torque_limit=a.torque_limit,
                   initial=a.initial, gains=a.gains,
                   gain=tuple(sorted((tune_cli.gains_file_overrides(a) | _gain_pairs(a.gain)).items())),
                   bounds=a.bounds,
                   design_box=tuple(a.design_box) if a.design_box else None, filter_init=a.filter_init,
                   theta_bounds=tuple(a.theta_bounds) if a.theta_bounds else None, law=a.law, cancel_a2=a.cancel_a2,
                   dsc_law=a.dsc_law, x3_law=a.x3_law, link_weight=a.link_weight,
                   transient=a.transient, record_every=a.record_every, record_rate=a.record_rate, backend=a.backend,
                   allow_large_dt=a.allow_large_dt,
                   max_steps=a.max_steps)


def check_output_dir(out: Path, *, files: tuple[str, ...] = ()) -> None:
    """Refuse, before any simulation, an output folder that cannot be created or written, or in which one of
    ``files`` is a folder (:func:`fjr_mujoco.atomic.check_dir_target`; creates nothing)."""
    from fjr_mujoco.atomic import check_dir_target
    check_dir_target(out, what="--out", files=files)


def _check_dt(a: argparse.Namespace, plan, result) -> dict[str, dict]:
    """--check-dt: the same controller rerun at dt * FACTOR twice; the verdicts (JSON-able, each with its one-line
    message). ``dt_check``: the control period held (only the plant's step refined: is the simulation of this
    sampled-data loop converged?); ``control_rate_check``: the control period refined with the step (how far is the
    sampled law from its continuous-time form?)."""
    from fjr_mujoco.convergence import TOL_RAD, check_dt
    from fjr_mujoco.run import build_run

    tol = a.check_dt_tol if a.check_dt_tol is not None else TOL_RAD
    out = {}
    for key, hold in (("dt_check", True), ("control_rate_check", False)):
        verdict = check_dt(lambda dt, hold=hold: build_run(plan.at_dt(dt, hold_control_period=hold)).simulate(),
                           plan.dt, factor=a.check_dt, tol_rad=tol, t_transient=plan.transient, base=result)
        out[key] = verdict.as_dict()
    return out


def _cmd_run(a: argparse.Namespace) -> int:
    from fjr_mujoco.run import build_run, plan_run

    spec = run_spec_from_args(a)
    out = Path(a.out)
    check_output_dir(out, files=RUN_FILES)  # every output checked before any work
    if a.video is not None:
        from fjr_mujoco.atomic import check_file_target
        check_file_target(a.video, what="--video")
        if Path(a.video).resolve() in {(out / f).resolve() for f in RUN_FILES}:
            raise ConfigError(f"--video {a.video} is one of the run's own outputs in --out {out}")
    plan = plan_run(spec)
    for note in plan.notes:
        print(f"fjr: {note}")
    robot = plan.robot
    if a.video is not None:  # refuse bad video options before the run, not after it
        from fjr_mujoco.render import check_options
        check_options(robot, fps=a.fps, width=a.width, height=a.height, camera=a.camera)
    if a.check_dt is not None:  # refused before the run, not after it
        f = a.check_dt
        if not (0 < f < 1) or abs(1 / f - round(1 / f)) > 1e-9 / f:
            raise ConfigError(f"--check-dt FACTOR must be 1/k for a whole k >= 2 (0.5, 0.25, ...: the check also "
                              f"reruns with the control period held, a whole number of the smaller steps), got {f:g}")
    if (out / "result.npz").exists():
        print(f"fjr: replacing the previous run in {out}")
    run = build_run(plan)
    bar = None
    if plan.steps > 50_000 and sys.stderr.isatty():  # long runs (tiny dt): show progress in simulated seconds
        from tqdm import tqdm
        bar = tqdm(total=round(spec.duration, 6), unit="sim s", desc="fjr run", leave=False,
                   bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} sim s [{elapsed}<{remaining}]")

    def progress(t: float) -> None:
        bar.n = round(t, 6)
        bar.refresh()

    try:
        result = run.simulate(meta={"case": spec.case, "command": " ".join(sys.argv)},
                              progress=progress if bar is not None else None)
    finally:
        if bar is not None:
            bar.close()
    written: list[Path] = []
    try:
        met = _write_run(a, plan, run, result, out, written)
    except KeyboardInterrupt:
        if result.interrupted:
            raise
        left = [str(out / f) for f in RUN_FILES if out / f not in written] + ([a.video] if a.video else [])
        t_end = result.time[-1] if result.time.size else 0.0
        print(f"fjr: interrupted while writing the outputs of a complete run (t = {t_end:.6g} s, not marked "
              f"interrupted): written {', '.join(map(str, written)) or 'nothing'}; not written {', '.join(left)}",
              file=sys.stderr)
        return EXIT_INTERRUPTED
    try:
        return _report_run(a, plan, run, result, out, met, written)
    except KeyboardInterrupt:
        if result.interrupted:
            raise
        print(f"fjr: interrupted after the outputs of a complete run were written to {out}"
              + (f" (the video {a.video} was not written)" if a.video and len(written) == len(RUN_FILES) else ""),
              file=sys.stderr)
        return EXIT_INTERRUPTED


#: Files ``fjr run`` writes in its --out folder
RUN_FILES = ("result.npz", "metrics.json", "tracking.png")


def _write_run(a: argparse.Namespace, plan, run, result, out: Path, written: list[Path]) -> dict:
    """Write ``fjr run``'s result, metrics and figure (appending each path to ``written``); returns the metrics."""
    from fjr_mujoco.plots import plot_tracking
    from fjr_mujoco.result import metrics, write_json

    written.append(result.save(out / "result.npz"))
    met = metrics(result, t_transient=plan.transient)
    met["controller"] = run.controller.describe().get("name", plan.spec.controller)
    if a.check_dt is not None and not result.interrupted:
        met.update(_check_dt(a, plan, result))
    written.append(write_json(out / "metrics.json", met))
    written.append(plot_tracking(result, out / "tracking.png"))
    return met


def _report_run(a: argparse.Namespace, plan, run, result, out: Path, met: dict, written: list[Path]) -> int:
    """``fjr run``'s summary lines, the video, and its exit code."""
    spec, robot = plan.spec, plan.robot
    dt = plan.dt
    done = int(round(result.time[-1] / dt)) + 1 if result.time.size else 0
    stopped = result.diverged or result.interrupted
    steps_text = f"stopped after {done} of {plan.steps} steps" if stopped else f"{plan.steps} steps"
    for note in result.meta.get("backend_notes", []):
        print(f"fjr: {note}")
    print(f"fjr: {robot.source}: {robot.n} flexible joint(s), controller {spec.controller} "
          f"({result.meta.get('backend', 'python')} loop), {steps_text} of "
          f"{dt:g} s" + (f", recorded every {plan.record_every}" if plan.record_every > 1 else ""))
    th = met["theta_hat_final"]
    print(f"  max |z1| (t >= {plan.transient:g} s) = {met['max_abs_error']:.4g} rad, RMS = {met['rms_error']:.4g} "
          f"rad, peak |u| = {met['peak_torque']:.4g} N m" + (f", theta-hat final = {th:.4g}" if th is not None else ""))
    limit = met["torque_limit"]
    print(f"  control period {plan.control_period:g} s ({plan.control_every} step(s)); applied torque peak "
          f"{met['peak_torque_applied']:.4g} N m, limit "
          + ("none" if not any(v is not None for v in limit) else f"{limit} N m")
          + f", saturated in {100 * met['saturation_fraction']:.3g} % of control periods")
    if not np.any(result.time >= plan.transient):
        if stopped:
            print(f"  (the run stopped at t = {met['t_end']:.4g} s, before the metrics window t >= "
                  f"{plan.transient:g} s: the error metrics are undefined)")
        else:
            print(f"  (no samples at t >= --transient {plan.transient:g} s: the error metrics are undefined; lower "
                  f"--transient)")
    if "dt_check" in met:
        period = plan.control_period
        print(f"  dt check (plant step refined, control period {period:g} s held): {met['dt_check']['message']}")
        print(f"  control-rate check (control period refined with the step): "
              f"{met['control_rate_check']['message']}")
    if result.meta["mujoco_warnings"]:
        print(f"  MuJoCo warnings: {result.meta['mujoco_warnings']}")
    print(f"  wrote {out / 'result.npz'}, {out / 'metrics.json'}, {out / 'tracking.png'}")
    if a.video is not None:  # also for a diverged run: renders what was kept
        from fjr_mujoco.render import render
        video = render(result, robot, a.video, fps=a.fps, width=a.width, height=a.height, camera=a.camera)
        written.append(video)
        print(f"  wrote {video}")
    if result.diverged:
        dv = result.divergence
        print(f"fjr: DIVERGED at t = {dv['time']:.6g} s (dt = {dt:g} s): {dv['signal']} {dv['reason']}; likely "
              f"cause: {dv['likely_cause']}; partial result kept in {out}", file=sys.stderr)
        return EXIT_DIVERGED
    if result.interrupted:
        print(f"fjr: interrupted at t = {result.time[-1] if result.time.size else 0:.6g} s; partial result kept "
              f"in {out}", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK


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


def _cmd_models(a: argparse.Namespace) -> int:
    from fjr_mujoco.robot import MODELS_DIR, load_robot
    if not MODELS_DIR.is_dir():
        raise ConfigError(_no_models_reason())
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
        raise ConfigError(_no_models_reason())
    if broken:
        print(f"fjr: error: {len(broken)} of the {len(folders)} folders in {MODELS_DIR} are not loadable models: "
              + "; ".join(f"{nm} ({why[:120]})" for nm, why in broken), file=sys.stderr)
        return EXIT_INPUT
    return EXIT_OK


# ---- fjr flexify (self-contained) -------------------------------------------------------------------------
def _add_flexify_parser(sub) -> None:
    f = sub.add_parser("flexify", help="turn a rigid MJCF/URDF arm into a flexible-joint model", description=(
        "Write OUT, a flexible-joint MJCF following the fjr convention, and scene.xml beside it, from the rigid "
        "model IN (MJCF or URDF; package:// meshes are resolved, meshes MuJoCo cannot read converted). With "
        "--robot NAME, IN defaults to that robot's URDF and the drive values come from examples/robots.toml. The "
        "drive values are required: --stiffness and --rotor-inertia, a --drives FILE.toml, or --robot; each is "
        "one value for every flexible joint or a comma list, one per flexible joint in model order. Grippers, "
        "fingers and non-hinge joints are left rigid (welded) unless --joints names them. Every output is checked "
        "before any work; the input is never overwritten, and an existing file fjr flexify did not write is replaced "
        "only with --force."))
    f.add_argument("paths", nargs="+", metavar="[IN] OUT",
                   help="rigid MJCF or URDF file (optional with --robot) and the flexible-joint MJCF to write")
    f.add_argument("--robot", default=None, metavar="NAME",
                   help="sourced drive values (and the URDF) of NAME from examples/robots.toml: ur5, panda, z1")
    f.add_argument("--drives", default=None, metavar="FILE.toml",
                   help="drive values from a TOML file (keys stiffness, rotor_inertia, motor_damping, joints, "
                        "exclude, home, timestep; see examples/robots.toml)")
    f.add_argument("--stiffness", default=None, help="joint stiffness K [N m/rad], > 0")
    f.add_argument("--rotor-inertia", default=None, help="reflected rotor inertia J [kg m^2], > 0")
    f.add_argument("--motor-damping", default=None, help="motor viscous damping B [N m s/rad], >= 0 (default 0)")
    f.add_argument("--joints", action="append", default=None, metavar="NAMES",
                   help="joints to make flexible: comma list of names or glob patterns (default: every hinge but "
                        "grippers/fingers/hands)")
    f.add_argument("--exclude", action="append", default=None, metavar="NAMES",
                   help="joints to leave rigid: comma list of names or glob patterns")
    f.add_argument("--package-path", action="append", default=[], metavar="DIR",
                   help="folder holding robot packages, for package://NAME/... URIs (repeatable; also searched: "
                        "ROS_PACKAGE_PATH, AMENT_PREFIX_PATH, installed Python distributions' share folders)")
    f.add_argument("--timestep", type=float, default=None,
                   help="output time step [s] (default: 0.1 / the fastest spring mode, printed)")
    f.add_argument("--torque-limit", default=None, metavar="none|VALUE[,VALUE...]",
                   help="motors' rated torque [N m], one value or one per flexible joint (default: the URDF's "
                        "<limit effort>, or the MJCF's actuatorfrcrange / actuator forcerange; none: no limit)")
    f.add_argument("--control-rate", type=float, default=None, metavar="HZ",
                   help="the arm's published control rate [Hz] written into the model (default: --robot's "
                        "control_rate in examples/robots.toml, else none: fjr run then uses 1 kHz)")
    f.add_argument("--force", action="store_true",
                   help="replace an existing OUT, scene.xml or mesh folder that fjr flexify did not write (without "
                        "it such a file is refused; the input is never overwritten)")
    f.add_argument("--home", default=None, metavar="Q1,...",
                   help="link angles [rad] of the keyframe 'home', one per flexible joint (default: the input's "
                        "'home', else the joint-range midpoints)")


def _per_joint_arg(text: str, option: str) -> float | list[float]:
    """One number, or a comma list (one per flexible joint, checked against the joints by flexify)."""
    try:
        vals = [float(x) for x in text.split(",")]
    except ValueError:
        raise ConfigError(f"--{option}: expected a number or a comma list of numbers, got '{text}'") from None
    return vals[0] if len(vals) == 1 else vals


def _name_list(items: list[str] | None) -> list[str] | None:
    if items is None:
        return None
    return [x.strip() for it in items for x in it.split(",") if x.strip()]


def _cmd_flexify(a: argparse.Namespace) -> int:
    from fjr_mujoco.flexify import ROBOTS_TOML, build_flexible, load_drives
    from fjr_mujoco.packages import package_folders, resolve_uri
    from fjr_mujoco.robot import load_robot

    if len(a.paths) > 2:
        raise ConfigError(f"flexify: expected [IN] OUT, got {len(a.paths)} paths")
    cfg: dict = {}
    origin = "the command line"
    if a.robot is not None:
        cfg = load_drives(ROBOTS_TOML, a.robot)
        origin = f"{ROBOTS_TOML.name} [{a.robot}]"
    if a.drives is not None:
        cfg |= load_drives(a.drives)
        origin = f"{a.drives}" if a.robot is None else f"{origin} and {a.drives}"
    if len(a.paths) == 2:
        src, out = Path(a.paths[0]), Path(a.paths[1])
    else:
        if "urdf" not in cfg:
            raise ConfigError("flexify: give IN and OUT, or --robot NAME (which names its URDF) and OUT")
        try:
            src = resolve_uri(cfg["urdf"], ROBOTS_TOML.parent, package_folders(tuple(a.package_path)),
                              what=f"robot '{a.robot}' URDF")
        except FjrError as exc:
            raise ConfigError(f"{exc} (the URDFs of examples/robots.toml come from 'pip install "
                              "example-robot-data')") from None
        out = Path(a.paths[0])
    if not src.is_file():
        raise ConfigError(f"flexify: input file '{src}' does not exist")
    from fjr_mujoco.flexify import check_outputs, written_by_flexify
    check_outputs(src, out, scene=True, force=a.force)  # before any work: nothing lost, nothing raw
    replaced = [p for p in (out, out.parent / "scene.xml") if p.is_file()]
    ours = [written_by_flexify(p) for p in replaced]
    params = {}
    for opt, key in (("stiffness", "stiffness"), ("rotor-inertia", "rotor_inertia"),
                     ("motor-damping", "motor_damping")):
        text = getattr(a, opt.replace("-", "_"))
        params[key] = _per_joint_arg(text, opt) if text is not None else cfg.get(key)
    missing = [k for k in ("stiffness", "rotor_inertia") if params[k] is None]
    if missing:
        raise ConfigError(
            f"flexify: no drive values for {' and '.join(missing)}: give --stiffness K and --rotor-inertia J "
            f"(one value or a comma list per joint), --drives FILE.toml, or --robot NAME (sourced values in "
            f"{ROBOTS_TOML}: ur5, panda, z1); fjr flexify has no default drive")
    if params["motor_damping"] is None:
        params["motor_damping"] = 0.0
    home = cfg.get("home")
    if a.home is not None:
        home = _per_joint_arg(a.home, "home")
        home = [home] if isinstance(home, float) else home
    timestep = a.timestep if a.timestep is not None else cfg.get("timestep")
    torque_limit = cfg.get("torque_limit")
    if a.torque_limit is not None:
        torque_limit = "none" if a.torque_limit == "none" else _per_joint_arg(a.torque_limit, "torque-limit")
    control_rate = a.control_rate if a.control_rate is not None else cfg.get("control_rate")
    argv = " ".join(x[2:] + "=" if x.startswith("--") else x for x in sys.argv[1:]).replace("= ", "=")
    header = (f"GENERATED by fjr flexify from {src.name} (command line, options without their '--'): {argv}\n"
              f"Drive values from {origin}.\n" + (cfg.get("sources", "") + "\n" if cfg.get("sources") else ""))
    try:
        rep = build_flexible(
            src, out, stiffness=params["stiffness"], rotor_inertia=params["rotor_inertia"],
            motor_damping=params["motor_damping"], joints=_name_list(a.joints) or cfg.get("joints"),
            exclude=_name_list(a.exclude) or cfg.get("exclude", ()), timestep=timestep, home=home,
            header=header.replace("--", "-"), package_path=a.package_path, scene=True, force=a.force,
            torque_limit=torque_limit, control_rate=control_rate)
    except ValueError as exc:
        raise ConfigError(" ".join(str(exc).split())) from None
    robot = load_robot(rep.scene)  # the output follows the convention (raises otherwise)
    print(f"fjr flexify: wrote {rep.path} and {rep.scene}"
          + (f" (replacing the previous {', '.join(p.name for p in replaced)}"
             + (", --force" if any(not was_ours for was_ours in ours) else "") + ")" if replaced else ""))
    print(f"  flexible joints ({len(rep.joints)}): {', '.join(rep.joints)}")
    if rep.rigid:
        print("  left rigid (welded at qpos0): " + "; ".join(f"{j} ({why})" for j, why in rep.rigid))
    print(f"  drive values from {origin}: K = {np.round(robot.stiffness, 6).tolist()} N m/rad, J = "
          f"{np.round(robot.rotor_inertia, 6).tolist()} kg m^2, B = {np.round(robot.motor_damping, 6).tolist()} "
          "N m s/rad")
    print(f"  keyframe 'home': q = {np.round(rep.home, 4).tolist()} rad ({rep.home_source})")
    print(f"  time step: {rep.timestep_rule}")
    lim = [v if np.isfinite(v) else None for v in rep.torque_limits]
    print(f"  motor torque limits (MuJoCo forcerange): {lim} N m"
          + (f"; control rate {rep.control_rate:g} Hz" if rep.control_rate is not None else ""))
    for note in rep.notes:
        print(f"  {note}")
    print(f"  run it: fjr run {rep.scene.parent} --duration 2   (the arms' default DSC law runs at dt = min(this "
          "step, 0.01 / omega_max); see 'fjr run --help')")
    return EXIT_OK


#: MuJoCo's warnings of a command with an output folder go to this file in it (appended, one line each)
MUJOCO_WARNINGS_LOG = "mujoco_warnings.log"


def _mujoco_warning_handler(a: argparse.Namespace):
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


def main(argv: list[str] | None = None) -> int:
    import mujoco

    parser = build_parser()
    a = parser.parse_args(argv)
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(_mujoco_warning_handler(a))
    compile_log = _show_compile_notes()
    try:
        commands = {"run": _cmd_run, "models": _cmd_models, "sweep": _cmd_sweep, "compare": _cmd_compare,
                    "flexify": _cmd_flexify, "cache": _cmd_cache, "tune": tune_cli.cmd_tune}
        return commands[a.command](a)
    except FjrError as exc:
        print(f"fjr: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("fjr: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        mujoco.set_mju_user_warning(previous)
        logging.getLogger("fjr_mujoco.compile").removeHandler(compile_log)


def _show_compile_notes() -> logging.Handler:
    """What the compiled loop compiles, and how long it takes, as notes on stdout for the command's duration
    (a first run in an empty compile cache compiles for 10-40 s: the user is told)."""
    handler = logging.StreamHandler(sys.stdout)
    handler.setFormatter(logging.Formatter("fjr: note: %(message)s"))
    log = logging.getLogger("fjr_mujoco.compile")
    log.setLevel(logging.INFO)
    log.addHandler(handler)
    return handler


if __name__ == "__main__":
    sys.exit(main())
