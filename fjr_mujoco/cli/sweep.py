"""``fjr sweep``: a Monte Carlo or gain study over a perturbation spec."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fjr_mujoco.cli import tune as tune_cli
from fjr_mujoco.cli.common import (
    EXIT_INPUT,
    EXIT_OK,
    RATE_DEFAULT,
    add_drive_options,
    check_output_dir,
    controller_names,
    load_study_spec,
    option_default,
    run_spec_from_args,
)
from fjr_mujoco.errors import ConfigError


def add_parser(sub) -> None:
    s = sub.add_parser("sweep", help="Monte Carlo / gain study over a perturbation spec", description=(
        "Run --samples samples of SPEC (TOML, see fjr_mujoco/sweep/spec.py) on MODEL, resumably, and write "
        "DIR/records/ (one JSON-lines file per task), DIR/table.csv, DIR/summary.json, DIR/figures/. Re-running the "
        "same command resumes."))
    s.add_argument("spec", help="perturbation spec (TOML)")
    s.add_argument("--model", required=True, help="model name (see 'fjr models') or path to an MJCF file")
    s.add_argument("--controller", default=None, help=f"controller: {', '.join(controller_names())} (default "
                                                        f"{option_default('controller')})")
    s.add_argument("--samples", type=int, default=100, help="number of samples (default 100)")
    s.add_argument("--seed", type=int, default=0, help="seed; sample i uses default_rng([seed, i]) (default 0)")
    s.add_argument("--out", default="runs/sweep", help="output folder (default runs/sweep)")
    s.add_argument("--workers", type=int, default=None, help="local worker processes (default: all cores)")
    s.add_argument("--duration", type=float, default=None,
                   help=f"simulated time per sample [s] (default {option_default('duration'):g})")
    s.add_argument("--initial", default=None,
                   help="initial state: reference, rest or consistent (default: as fjr run, see 'fjr run --help')")
    s.add_argument("--transient", type=float, default=None,
                   help="metrics window starts here [s] (default min(5, duration / 4), as fjr run)")
    s.add_argument("--theta-bounds", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="project theta-hat onto [LO, HI] (a robustification, not the printed law)")
    s.add_argument("--bounds", default=None,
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
    add_drive_options(s, default_rate=RATE_DEFAULT)
    tune_cli.add_gains_file_argument(s)
    s.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask distributed scheduler address (e.g. tcp://host:8786) instead of local processes")
    s.add_argument("--batch", type=int, default=16, metavar="N",
                   help="samples per worker task (one DIR/records file each), stepped together by mujoco.batch "
                        "when their runs compile (default 16; 1: one at a time); the results are the same")
    s.add_argument("--no-figures", action="store_true", help="skip the figures")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")


def cmd(a: argparse.Namespace) -> int:
    from fjr_mujoco.sweep import SweepConfig, run_sweep

    if a.workers is not None and a.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {a.workers}")
    from fjr_mujoco.sweep.runner import OUTPUT_FILES, check_seed
    check_seed(a.seed)
    check_output_dir(Path(a.out), files=OUTPUT_FILES)
    spec = load_study_spec(a.spec)
    # the run's settings (controller, bounds, gains, design box ...) are checked by the run builder
    # (fjr_mujoco.run.RunSpec), before anything is written
    # bounds 'design' is the builder's default (None)
    run = run_spec_from_args(a, **({"bounds": None} if a.bounds == "design" else {}))
    if a.gains_file is not None:  # read as fjr run --gains-file reads it; its gains are the sweep's nominal gains
        from fjr_mujoco.tune import gains_file_spec
        run = gains_file_spec(run, a.gains_file)
    cfg = SweepConfig(run=run, spec=spec, seed=a.seed)
    info: dict = {}
    s = run_sweep(cfg, a.samples, a.out, workers=a.workers, scheduler=a.scheduler, progress=not a.no_progress,
                  figures=not a.no_figures, batch=a.batch, info=info)
    err = s["max_abs_error_total"] or {}
    print(f"fjr sweep: ran {info['ran']} samples in {info['wall_s']:.1f} s ({info['rate']:.1f} samples/s, start-up "
          f"included; {info['reused']} already done)")
    print(f"fjr sweep: {s['samples']} samples: {s['ok']} ok, {s['diverged']} diverged, {s['invalid']} invalid "
          f"(success rate {s['success_rate']:.3g}); median max|z1| = {err.get('p50', float('nan')):.4g} rad, "
          f"worst {err.get('max', float('nan')):.4g} rad")
    print(f"  wrote {Path(a.out) / 'table.csv'}, {Path(a.out) / 'summary.json'}, {Path(a.out) / 'figures'} "
          f"(records: {Path(a.out) / 'records'})")
    if s["invalid"] == s["samples"]:
        first = " ".join(str((s.get("invalid_examples") or ["?"])[0]).split())
        print(f"fjr: error: every one of the {s['samples']} samples is invalid (first: {first})", file=sys.stderr)
        return EXIT_INPUT
    return EXIT_OK
