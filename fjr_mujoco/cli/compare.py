"""``fjr compare``: controllers x models x {nominal, perturbed}."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from fjr_mujoco.cli.common import (
    EXIT_INPUT,
    EXIT_OK,
    RATE_DEFAULT,
    add_drive_options,
    check_output_dir,
    controller_names,
    load_study_spec,
    no_models_reason,
    once,
    run_options,
)
from fjr_mujoco.errors import ConfigError


def add_parser(sub) -> None:
    from fjr_mujoco.compare import DEFAULT_PAIR, DEFAULT_SAMPLES
    c = sub.add_parser("compare", help="controllers x models, like for like: nominal runs and paired samples",
                       description=(
        "Run every controller on every model like for like: the same control rate and torque rating (the model's "
        "defaults, as fjr run), the controller's stated default gains or a tuned gains file, a nominal run and "
        "the SAME perturbation samples for every controller (paired; default spec "
        "examples/specs/compare_default.toml: every joint's drive and link +-20 %, hardening spring, rotor "
        f"friction, payload; {DEFAULT_SAMPLES} samples). Writes DIR/table.md, DIR/table.csv and DIR/pairs.csv "
        "(byte-reproducible: success rates with 95 % Wilson intervals, median and p90 of max |z1|, RMS applied "
        "torque, saturation, what each controller and its gain rule read of the model; paired differences with "
        "bootstrap intervals), DIR/timings.csv (the wall-clock compute times), DIR/compare.png and every run under "
        "DIR/runs/. A pair that cannot run is listed with the reason; when none can, the command fails (exit 2)."))
    c.add_argument("--models", nargs="+", default=None, metavar="MODEL",
                   help="models (names or MJCF paths; default: every shipped model)")
    c.add_argument("--controllers", nargs="+", default=None, metavar="NAME",
                   help="controllers (default: all: " + ", ".join(controller_names()) + ")")
    c.add_argument("--duration", type=float, default=10.0, help="simulated time of every run [s] (default 10)")
    c.add_argument("--spec", default="default",
                   help="perturbation spec (TOML) of the samples; default: examples/specs/compare_default.toml "
                        "(its header says what it draws); none: nominal runs only")
    c.add_argument("--samples", type=int, default=DEFAULT_SAMPLES,
                   help=f"samples of --spec per pair, the same for every controller (default {DEFAULT_SAMPLES})")
    c.add_argument("--pair", action="append", default=None, metavar="A,B",
                   help="controllers whose paired difference of max |z1| (A - B, bootstrap interval) is reported; "
                        f"repeatable (default {','.join(DEFAULT_PAIR)} when both are compared)")
    c.add_argument("--gains-file", action="append", default=[], metavar="CONTROLLER=FILE.json",
                   help="tuned gains of one controller (a gains file of 'fjr tune', read as 'fjr run --gains-file' "
                        "reads it, for every model); repeatable, one per controller; the table says which gains "
                        "were tuned")
    c.add_argument("--gains-dir", default=None, metavar="DIR",
                   help="a folder of gains files named MODEL_CONTROLLER.json (as examples/gains/): each pair uses "
                        "its own file when there is one, else its stated defaults (said in the table); a "
                        "--gains-file for a controller wins over the folder")
    c.add_argument("--batch", type=int, default=None, metavar="N",
                   help="samples per worker task (as fjr sweep --batch; the results are the same; default: the "
                        "samples in two tasks per worker, at most 16)")
    c.add_argument("--seed", type=int, default=0, help="seed of the perturbation samples (default 0)")
    c.add_argument("--max-steps", type=float, default=2e7,
                   help="pairs needing more physics steps than this are listed as not run (default 2e7)")
    c.add_argument("--workers", type=int, default=None, help="worker processes of the sweeps (default: all cores)")
    c.add_argument("--out", default="runs/compare", help="output folder (default runs/compare)")
    add_drive_options(c, default_rate=RATE_DEFAULT)


def cmd(a: argparse.Namespace) -> int:
    from fjr_mujoco.compare import CompareConfig, run_compare
    from fjr_mujoco.robot import available_models, resolve_model_path
    from fjr_mujoco.run import CONTROLLERS

    models = once(a.models or available_models(), "model", key=lambda m: str(resolve_model_path(m)))
    if not models:
        raise ConfigError(no_models_reason())
    controllers = once(a.controllers or CONTROLLERS, "controller")
    for c in controllers:
        if c not in CONTROLLERS:
            raise ConfigError(f"controller '{c}' is unknown; choose from {', '.join(CONTROLLERS)}")
    from fjr_mujoco.compare import DEFAULT_SPEC, default_spec_path
    spec = None if a.spec == "none" else a.spec
    if spec is not None:
        load_study_spec(default_spec_path() if spec == DEFAULT_SPEC else spec)
    files = {}
    for item in a.gains_file:
        ctl, sep, path = item.partition("=")
        if not sep or not ctl.strip() or not path.strip():
            raise ConfigError(f"--gains-file expects CONTROLLER=FILE.json, got '{item}'")
        if ctl.strip() in files:
            raise ConfigError(f"--gains-file: controller '{ctl.strip()}' given twice")
        files[ctl.strip()] = path.strip()
    pairs = None
    if a.pair is not None:
        pairs = []
        for item in a.pair:
            names = [x.strip() for x in item.split(",")]
            if len(names) != 2 or not all(names):
                raise ConfigError(f"--pair expects A,B (two controller names), got '{item}'")
            pairs.append(tuple(names))
    if a.batch is not None and a.batch < 1:
        raise ConfigError(f"--batch must be >= 1, got {a.batch}")
    if a.samples < 1:
        raise ConfigError(f"--samples must be >= 1, got {a.samples}")
    if not (np.isfinite(a.duration) and a.duration > 0):
        raise ConfigError(f"--duration must be > 0 s and finite, got {a.duration}")
    if not a.max_steps > 0:
        raise ConfigError(f"--max-steps must be > 0, got {a.max_steps}")
    if a.workers is not None and a.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {a.workers}")
    out = Path(a.out)
    cfg = CompareConfig(models=models, controllers=controllers, duration=a.duration, spec=spec, samples=a.samples,
                        seed=a.seed, max_steps=a.max_steps, workers=a.workers, gains_files=tuple(files.items()),
                        gains_dir=a.gains_dir,
                        pairs=None if pairs is None else tuple(pairs), batch=a.batch,
                        **{k: v for k, v in run_options(a).items()
                           if k in ("control_rate", "torque_limit", "actuator_delay")})
    from fjr_mujoco.compare import gains_file_for, pair_spec
    from fjr_mujoco.errors import FjrError
    for m in models:  # every gains file read and checked before any run (one line: file and gain)
        for ctl in controllers:
            path = gains_file_for(cfg, m, ctl)
            if path is None:
                continue
            try:
                pair_spec(cfg, m, ctl)
            except FjrError as exc:
                if str(exc).startswith(f"--gains-file {path}"):
                    raise
                # any other refusal of the pair is listed in the table by run_compare
    from fjr_mujoco.compare import OUTPUT_FILES
    check_output_dir(out, files=OUTPUT_FILES)
    rows = run_compare(cfg, out)
    ok = sum(r["status"] == "ok" for r in rows)
    print(f"fjr compare: {len(rows)} pairs, {ok} ran to the end; wrote {out / 'table.md'}, {out / 'table.csv'}, "
          f"{out / 'pairs.csv'}, {out / 'timings.csv'}, {out / 'compare.png'}")
    if all(r["status"] == "not run" for r in rows):
        first = rows[0]
        print(f"fjr: error: none of the {len(rows)} pair(s) could run (first: {first['model']} / "
              f"{first['controller']}: {first['note']}); {out / 'table.md'} gives each reason", file=sys.stderr)
        return EXIT_INPUT
    return EXIT_OK
