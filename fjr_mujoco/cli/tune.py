"""``fjr tune`` and ``fjr run --gains-file``: the command-line side of :mod:`fjr_mujoco.tune`.

Hooked into :mod:`fjr_mujoco.cli` by :func:`add_parser` (the subcommand), :func:`add_gains_file_argument`
(the option of ``fjr run``), :func:`gains_file_overrides` (the file's gains, under ``--gain``) and :func:`cmd`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from fjr_mujoco.errors import ConfigError

_SPEC_FIXED = ("model", "controller", "duration", "gain", "transient")  # given by their own options


def add_parser(sub) -> None:
    from fjr_mujoco.tune import DEFAULT_DURATION, DEFAULT_SPREAD, OBJECTIVE, SAMPLERS
    t = sub.add_parser("tune", help="tune a controller's gains on the nominal model (equal budget for all)",
                       description=(
        "Search the gains of --controller on MODEL (nominal, through the run builder) with Optuna, --budget "
        "complete trials, and write the best gains to --out (JSON; 'fjr run --gains-file' reads it). Every "
        "positive gain of the controller is searched log-uniformly on [x / spread, x * spread] about its default "
        "x (a per-joint gain as one number for every joint). Objective: " + OBJECTIVE + ". The study lives in "
        "--storage (SQLite): rerunning the same command resumes it, a killed run loses no completed trial."))
    t.add_argument("model", help="model name (see 'fjr models') or path to an MJCF file")
    t.add_argument("--controller", required=True, help="controller to tune (see 'fjr run --help')")
    t.add_argument("--budget", type=int, required=True, help="number of complete trials (simulated runs)")
    t.add_argument("--seed", type=int, default=0, help="sampler seed (default 0): the same seed, the same gains")
    t.add_argument("--sampler", default="tpe", choices=SAMPLERS,
                   help="tpe (default), cmaes (started at the default gains) or random")
    t.add_argument("--storage", default=None, metavar="FILE.db",
                   help="SQLite file of the study (default: --out with the suffix .db)")
    t.add_argument("--workers", type=int, default=1,
                   help="worker processes sharing the storage (default 1; > 1 is not reproducible trial by trial)")
    t.add_argument("--out", default=None, metavar="FILE.json",
                   help="gains file to write (default runs/tune/MODEL_CONTROLLER.json)")
    t.add_argument("--duration", type=float, default=DEFAULT_DURATION,
                   help=f"simulated time of every trial [s] (default {DEFAULT_DURATION:g})")
    t.add_argument("--transient", type=float, default=None,
                   help="the objective's window starts here [s] (default min(5, duration / 4), as fjr run)")
    t.add_argument("--spread", type=float, default=DEFAULT_SPREAD,
                   help=f"search range factor about each default gain (default {DEFAULT_SPREAD:g})")
    t.add_argument("--params", default=None, metavar="NAMES",
                   help="comma list of the gains to search (default: every positive gain)")
    t.add_argument("--gain", action="append", default=[], metavar="NAME=VALUE",
                   help="fix a gain (not searched unless also in --params, which then starts from it)")
    t.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", dest="spec_set",
                   help="any other RunSpec field of the nominal run, e.g. --set dt=5e-4 --set control_every=2 "
                        "--set dsc_law=printed (JSON values: numbers, true/false, null, [lo, hi]; else text)")


def _value(text: str):
    try:
        v = json.loads(text)
    except json.JSONDecodeError:
        return text
    return tuple(v) if isinstance(v, list) else v


def spec_overrides(items: list[str]) -> dict:
    """--set FIELD=VALUE pairs as run options (:data:`fjr_mujoco.run.RUN_OPTIONS`, the flat names of
    :meth:`RunSpec.from_options <fjr_mujoco.run.RunSpec.from_options>`); unknown fields refused with the list."""
    from fjr_mujoco.run import RUN_OPTIONS
    names = [name for name in RUN_OPTIONS if name not in _SPEC_FIXED]
    out = {}
    for it in items:
        key, sep, val = it.partition("=")
        key = key.strip().replace("-", "_")
        if not sep:
            raise ConfigError(f"--set expects FIELD=VALUE, got '{it}'")
        if key not in names:
            raise ConfigError(f"--set {key}: not a RunSpec field; choose one of {', '.join(names)} (model, "
                              "controller, duration, transient and gains have their own options)")
        out[key] = _value(val.strip())
    return out


def fixed_gains(items: list[str]) -> dict[str, float]:
    """--gain NAME=VALUE pairs (as ``fjr run --gain``; parsed here so that this module does not import the CLI)."""
    out = {}
    for it in items:
        key, sep, val = it.partition("=")
        try:
            out[key.strip()] = float(val) if sep else None
        except ValueError:
            raise ConfigError(f"--gain {key}: value must be a number, got '{val}'") from None
        if out[key.strip()] is None:
            raise ConfigError(f"--gain expects NAME=VALUE, got '{it}'")
    return out


def cmd(a: argparse.Namespace, argv: list[str] | None = None) -> int:
    from fjr_mujoco.cli.common import run_spec_from_args
    from fjr_mujoco.tune import TuneConfig, tune, write_gains_file

    spec = run_spec_from_args(a, gain=tuple(sorted(fixed_gains(a.gain).items())), **spec_overrides(a.spec_set))
    params = tuple(x.strip() for x in a.params.split(",") if x.strip()) if a.params else None
    cfg = TuneConfig(spec=spec, budget=a.budget, seed=a.seed, sampler=a.sampler, spread=a.spread, params=params)
    out = Path(a.out) if a.out else Path("runs/tune") / f"{Path(str(a.model)).stem}_{a.controller}.json"
    storage = Path(a.storage) if a.storage else out.with_suffix(".db")
    command = "fjr " + " ".join(sys.argv[1:] if argv is None else argv)
    res = tune(cfg, storage, workers=a.workers, command=command)
    write_gains_file(out, res.record)
    r = res.record
    for note in res.notes:
        print(f"fjr tune: {note}")
    print(f"fjr tune: {r['model']}, {r['controller']}: {res.complete} complete trials ({res.failed} failed and "
          f"redone) in {res.wall_s:.1f} s with {a.workers} worker(s), sampler {r['sampler']}, seed {r['seed']}, "
          f"{spec.duration:g} s runs at dt = {r['dt']:g} s, window t >= {r['transient']:g} s")
    dv = r["default_value"]
    print(f"  objective: {r['objective']}")
    print(f"  best: {r['value']:.4g} (trial {r['best_trial']}; the defaults: "
          f"{'n/a' if dv is None else format(dv, '.4g')}); gains: "
          + ", ".join(f"{k} = {v:.4g}" for k, v in r["gains"].items()))
    print(f"  wrote {out} (study '{r['study']}' in {storage}); use it: fjr run {r['model']} --controller "
          f"{r['controller']} --gains-file {out}")
    return 0


# ---- fjr run --gains-file ---------------------------------------------------------------------------------
def add_gains_file_argument(parser) -> None:
    parser.add_argument("--gains-file", default=None, metavar="FILE.json",
                        help="gains from a file written by 'fjr tune' (for this model and controller; --gain "
                             "overrides single gains on top)")


def gains_file_overrides(a: argparse.Namespace, controller: str) -> dict[str, float]:
    """The gains of ``--gains-file`` (empty without it), checked against the run's model and ``controller``."""
    if getattr(a, "gains_file", None) is None:
        return {}
    from fjr_mujoco.tune import load_gains_file
    return load_gains_file(a.gains_file, a.model, controller)
