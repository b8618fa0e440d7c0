"""``fjr run``: one closed-loop run, its outputs and its report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from fjr_mujoco.cli import tune as tune_cli
from fjr_mujoco.cli.common import (
    EXIT_DIVERGED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    RATE_DEFAULT,
    add_drive_options,
    check_output_dir,
    controller_names,
    gain_pairs,
    option_default,
)
from fjr_mujoco.cli.common import run_spec_from_args as common_run_spec
from fjr_mujoco.errors import ConfigError


def add_parser(sub) -> None:
    r = sub.add_parser("run", help="simulate one closed-loop run", description=(
        "Simulate MODEL (a name under models/ or a path to an MJCF file) under a controller and write "
        "DIR/result.npz, DIR/metrics.json and DIR/tracking.png."))
    r.add_argument("model", help="model name (see 'fjr models') or path to an MJCF file")
    r.add_argument("--controller", default=None, help=f"controller: {', '.join(controller_names())} (default "
                                                        f"{option_default('controller')})")
    r.add_argument("--case", default=None, help="the paper's single-link case a or b (single-link models only)")
    r.add_argument("--duration", type=float, default=None,
                   help=f"simulated time [s] (default {option_default('duration'):g})")
    r.add_argument("--dt", type=float, default=None, help="physics time step [s] (default: the model's)")
    r.add_argument("--control-every", type=int, default=None,
                   help="control period as a whole number of physics steps (instead of --control-rate)")
    add_drive_options(r, default_rate=RATE_DEFAULT)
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
    r.add_argument("--filter-init", default=None,
                   help=f"DSC filter initial values: {option_default('filter_init')} (default) or printed")
    r.add_argument("--theta-bounds", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="project theta-hat onto [LO, HI] (a robustification, not the printed law)")
    r.add_argument("--law", default=None,
                   help=f"backstepping: {option_default('law')} (default), printed, knownB (B = J known; not "
                        "Assumption 2)")
    r.add_argument("--dsc-law", default=None,
                   help="DSC first virtual control: printed (eq. 41), feedforward, scaled or feedforward_scaled "
                        "(derived variants, docs/theory/derivations.md, gains from their rule at the run's dt); "
                        "default: "
                        "printed on one joint or with --case, feedforward_scaled on arms")
    r.add_argument("--drive-terms", default=None, metavar="none|spring_bias|spring_bias_gravity",
                   help="the DSC variants' real-drive elements (docs/theory/derivations.md, 'Real-drive elements'): "
                        "spring_bias = spring-torque feed-forward (reads K), a learnt per-joint deflection in x3*, "
                        "no adaptation while the command is at the rating; spring_bias_gravity adds the nominal "
                        "gravity K^-1 h(qd) (model-based, --backend python; DSC only); none = the variant alone; "
                        "default: spring_bias on a real drive (control period > physics step or a rated motor), else "
                        "none. Backstepping too (its rule's variants; x4* gets b-hat')")
    r.add_argument("--bias-init", default=None, metavar="deflection|zero",
                   help="backstepping with drive terms: b-hat(0), the measured deflection x3(0) - x1(0) within its "
                        "bound (no start-up burst) or zero; default deflection")
    r.add_argument("--command-limits", default=None, metavar="none|rated",
                   help="the derived DSC variants' command limits (docs/theory/derivations.md, 'Command limits'; not "
                        "the printed law): rated = the rotor filter's input held within the deflection a rated motor "
                        "can hold, |x3c - x1| <= margin x rating / K, with the compensated errors of "
                        "command-filtered backstepping driving the adaptation; default none")
    r.add_argument("--deflection-margin", type=float, default=None, metavar="X",
                   help="--command-limits rated: the margin on rating / K (default 1)")
    r.add_argument("--rotor-speed-limit", type=float, default=None, metavar="RAD_S",
                   help="command limits: |x4c| <= this on every joint (default none)")
    r.add_argument("--filter-rate-limit", type=lambda t: _pair(t, "--filter-rate-limit"), default=None,
                   metavar="R3,R4", help="command limits: |x3bar'| <= R3 [rad/s], |x4bar'| <= R4 [rad/s^2] (inf: "
                                         "none; default none)")
    r.add_argument("--bias-rate", type=float, default=None, metavar="RAD_S",
                   help="kappa_b of the deflection estimate, gamma_b = kappa_b / (c1 + 1) [rad/s] (default 3)")
    r.add_argument("--blend", type=float, default=None, metavar="SECONDS",
                   help="soft start: the reference blends in from the initial link angles over this time (quintic; "
                        "0: none); default 2 s from --initial rest on an arm, else 0")
    r.add_argument("--link-bandwidth", type=_bandwidth, default=None, metavar="RAD_S|auto|rule|search",
                   help="the DSC variants' link bandwidth w_l [rad/s] for their gain rule; 'rule': the fastest the "
                        "control period allows; 'search': chosen with the bias rate for the rate and the rating "
                        "by simulating the nominal model (fjr_mujoco/rule_search.py; up to ~12 runs of "
                        "10 s whatever --duration, cached); 'auto' (default): the search shipped for this model "
                        "and run in examples/designs/ when one matches (the shipped arms' defaults), else the rule")
    r.add_argument("--x3-law", default=None,
                   help="backstepping first virtual control: printed (eq. 19), feedforward, scaled or "
                        "feedforward_scaled (the DSC variants' derivation for Theorem 1, docs/theory/derivations.md; "
                        "gains "
                        "from tuning.suggest_backstepping at the run's dt); default: printed on one joint or with "
                        "--case, feedforward_scaled on arms")
    r.add_argument("--link-weight", default=None,
                   help=f"scaled DSC and backstepping variants: {option_default('link_weight')} (default) or scalar "
                        "link weight")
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
    r.add_argument("--max-steps", type=float, default=None,
                   help="refuse runs of more physics steps than this (default 2e7, about 20-60 min)")
    r.add_argument("--record-every", type=int, default=None, metavar="N",
                   help="keep one record row every N physics steps (default: 1, or as many as keep the record "
                        "under 1e6 rows); the divergence test still runs every step")
    r.add_argument("--record-rate", type=float, default=None, metavar="HZ",
                   help="keep about HZ record rows per simulated second (instead of --record-every): the record's "
                        "size then does not depend on dt")
    r.add_argument("--backend", default=None,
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


def _pair(text: str, option: str) -> tuple[float, float]:
    try:
        vals = tuple(float(x) for x in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 2:
        raise argparse.ArgumentTypeError(f"{option} expects two numbers A,B, got '{text}'")
    return vals


def _bandwidth(text: str):
    """--link-bandwidth: a positive number [rad/s] or one of the words auto, rule, search."""
    if text in ("auto", "rule", "search"):
        return text
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number [rad/s], 'auto', 'rule' or 'search', got {text!r}") \
            from None


def run_spec_from_args(a: argparse.Namespace):
    """The :class:`~fjr_mujoco.run.RunSpec` described by ``fjr run``'s arguments (the namespace stops here): the
    run options of :func:`fjr_mujoco.cli.common.run_spec_from_args`, the gains of --gains-file under --gain."""
    bw = a.link_bandwidth
    spec = common_run_spec(a, link_bandwidth=bw if isinstance(bw, float) else None,
                           **({"knobs": bw} if bw in ("auto", "rule") else {}))
    return spec.with_gains(tune_cli.gains_file_overrides(a, spec.controller) | gain_pairs(a.gain))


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


def cmd(a: argparse.Namespace) -> int:
    spec = run_spec_from_args(a)
    background = None
    if spec.loop.backend != "python":  # first run only: the loop compiles on another core while this process sets
        from fjr_mujoco.compiled.codegen import compile_loop_in_background  # up the run and compiles its law
        background = compile_loop_in_background()
    try:
        return _cmd(a, spec)
    finally:  # a run refused or stopped before it needed the loop: its compile is not waited for
        if background is not None and background.poll() is None:
            background.terminate()


def _cmd(a: argparse.Namespace, spec) -> int:
    from fjr_mujoco.run import build_run, plan_run

    if a.gains_file is not None:  # the file's gains checked against the controller's, naming the file and gain
        from dataclasses import replace

        from fjr_mujoco.tune import gains_file_spec
        gains_file_spec(replace(spec, gain=()), a.gains_file)
    out = Path(a.out)
    check_output_dir(out, files=RUN_FILES)  # every output checked before any work
    if a.video is not None:
        from fjr_mujoco.atomic import check_file_target
        check_file_target(a.video, what="--video")
        if Path(a.video).resolve() in {(out / f).resolve() for f in RUN_FILES}:
            raise ConfigError(f"--video {a.video} is one of the run's own outputs in --out {out}")
    searched = None
    if a.link_bandwidth == "search":  # the rule's knobs chosen on the nominal model before the plan (rule_search.py)
        from fjr_mujoco.rule_search import search
        print("fjr: --link-bandwidth search: simulating the nominal model for the rule's link bandwidth and bias "
              "rate (cached after the first time)")
        searched = search(spec, progress=lambda c: print(
            f"fjr:   link bandwidth {c.link_bandwidth:.4g} rad/s, bias rate {c.bias_rate:g} rad/s: objective "
            f"{c.score:.4g} rad ({c.reason})"))
        spec = searched.spec
        print(f"fjr: {searched.summary()}")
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
        met = _write_run(a, plan, run, result, out, written, searched)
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


def _write_run(a: argparse.Namespace, plan, run, result, out: Path, written: list[Path], searched=None) -> dict:
    """Write ``fjr run``'s result, metrics and figure (appending each path to ``written``); returns the metrics."""
    from fjr_mujoco.guarantee import run_bound
    from fjr_mujoco.plots import plot_tracking
    from fjr_mujoco.result import metrics, write_json

    written.append(result.save(out / "result.npz"))
    met = metrics(result, t_transient=plan.transient)
    met["controller"] = run.controller.describe().get("name", plan.spec.controller)
    met["theorem_bound"] = run_bound(plan, result)
    if searched is not None:  # what the rule search simulated and what it reads of the model
        met["rule_search"] = searched.as_dict()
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
    from fjr_mujoco.guarantee import summary
    print(f"  {summary(met['theorem_bound'])} (metrics.json: theorem_bound)")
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
