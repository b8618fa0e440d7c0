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
)
from fjr_mujoco.errors import ConfigError


def add_parser(sub) -> None:
    c = sub.add_parser("compare", help="controllers x models x {nominal, perturbed}: a table, a CSV and a figure",
                       description=(
        "Run every controller on every model with its defaults (each at the time step it needs), optionally under a "
        "perturbation sweep, and write DIR/table.md, DIR/table.csv (byte-reproducible), DIR/timings.csv (the "
        "wall-clock compute times), DIR/compare.png and every run under DIR/runs/. A pair that cannot run is listed "
        "with the reason; when none can, the command fails (exit 2)."))
    c.add_argument("--models", nargs="+", default=None, metavar="MODEL",
                   help="models (names or MJCF paths; default: every shipped model)")
    c.add_argument("--controllers", nargs="+", default=None, metavar="NAME",
                   help="controllers (default: all: " + ", ".join(controller_names()) + ")")
    c.add_argument("--duration", type=float, default=10.0, help="simulated time of every run [s] (default 10)")
    c.add_argument("--spec", default=None, help="perturbation spec (TOML) for the perturbed columns")
    c.add_argument("--samples", type=int, default=8, help="samples of --spec per pair (default 8)")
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
    if a.spec is not None:
        load_study_spec(a.spec)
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
