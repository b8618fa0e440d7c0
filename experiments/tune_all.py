"""Every shipped model x controller tuned by ``fjr tune`` with ONE budget and horizon (issue 23): examples/gains/.

Each (model, controller) study is the command

    fjr tune MODEL --controller NAME --budget BUDGET --seed 0 --duration DURATION --out examples/gains/MODEL_NAME.json

(run through the CLI's own parser, so the file's ``command`` key is the command that rebuilds it), with the same
optimiser (TPE, seed 0, one worker: reproducible trial by trial, see fjr_mujoco/tune.py), the same budget and the
same horizon for every pair. The horizon is ``fjr compare``'s run length (10 s), so the objective's window
(t >= min(5 s, duration / 4) = 2.5 s) is the window of the comparison's nominal max |z1|: a gain set is never
scored on less of the run than the table reports. Everything else is the run builder's default for the model,
as in ``fjr compare``: the control rate, the torque rating, the nominal plant.

Resumable: a pair whose gains file exists is skipped (``--force`` retunes it, deleting its study), and so is one
that another invocation is tuning (a lock file, ``MODEL_NAME.lock``, not in git: two workers on one study would
make it irreproducible); a killed study resumes from its SQLite file (``MODEL_NAME.db`` beside the gains file, not
in git). A pair the run builder refuses (a gain rule that finds no gains at the model's control rate) gets no
file; the page lists it with the builder's message. Backstepping pairs run after every other controller.

``--jobs N`` runs N studies at once (each still one worker, so each is reproducible; only the wall time changes).
Every run rewrites docs/results/tune_all.md, over every shipped pair, from the gains files present
(``--page-only``: only that), and records each study's wall time, with the load average, in
examples/gains/timings.json (a measurement, not part of any gains file).

    PYTHONPATH=. python experiments/tune_all.py [--models M ...] [--controllers C ...] [--force] [--jobs N]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from _pages import ROOT, commit

BUDGET = 40  # complete trials per study, every pair
DURATION = 10.0  # [s] simulated time of every trial: fjr compare's run length
SEED = 0
GAINS_DIR = ROOT / "examples" / "gains"
PAGE = ROOT / "docs" / "results" / "tune_all.md"
TIMINGS = "timings.json"  # in the gains folder: wall time of each study [s] and the load average at its end
LAST = ("backstepping",)  # tuned after every other controller (its defaults are being changed elsewhere)
#: models from the cheapest trial to the dearest (panda_flex: dt = 1e-5 s, 1e6 steps a 10 s trial)
MODEL_ORDER = ("single_link", "two_link_paper", "two_link_planar", "three_link", "panda_flex")


def tune_argv(model: str, controller: str, out_dir: Path) -> list[str]:
    """The ``fjr tune`` arguments of one pair (the file's ``command`` key, with the path as given)."""
    out = out_dir / f"{model}_{controller}.json"
    try:
        out = out.relative_to(ROOT)
    except ValueError:
        pass
    return ["tune", model, "--controller", controller, "--budget", str(BUDGET), "--seed", str(SEED),
            "--duration", f"{DURATION:g}", "--out", str(out)]


def refusal(model: str, controller: str) -> str | None:
    """The run builder's one-line refusal of the pair's nominal run (None when it plans)."""
    from fjr_mujoco.errors import FjrError
    from fjr_mujoco.run import RunSpec, plan_run
    try:
        plan_run(RunSpec.from_options(model, controller=controller, duration=DURATION))
    except FjrError as exc:
        return " ".join(str(exc).split())
    return None


def tune_one(model: str, controller: str, out_dir: str, force: bool) -> dict:
    """Tune one pair (in this process); returns what happened: skipped, refused or tuned with its wall time."""
    os.chdir(ROOT)
    out_dir = Path(out_dir)
    out = out_dir / f"{model}_{controller}.json"
    if out.exists() and not force:
        return {"model": model, "controller": controller, "status": "exists"}
    import fcntl
    lock = open(out.with_suffix(".lock"), "w")  # noqa: SIM115 (held until this function returns)
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:  # another tune_all is on this study: two workers would make it irreproducible
        return {"model": model, "controller": controller, "status": "busy (another tune_all is tuning it)"}
    if out.exists() and not force:  # finished while we waited for the lock
        return {"model": model, "controller": controller, "status": "exists"}
    why = refusal(model, controller)
    if why is not None:
        return {"model": model, "controller": controller, "status": "refused", "note": why}
    if force:
        out.unlink(missing_ok=True)
        out.with_suffix(".db").unlink(missing_ok=True)
    from fjr_mujoco.cli import build_parser
    from fjr_mujoco.cli import tune as tune_cli
    argv = tune_argv(model, controller, out_dir)
    t0 = time.perf_counter()
    tune_cli.cmd(build_parser().parse_args(argv), argv)
    wall = time.perf_counter() - t0
    return {"model": model, "controller": controller, "status": "tuned", "wall_s": wall,
            "load_average": os.getloadavg()}


def _order(models, controllers):
    first = [(m, c) for c in controllers if c not in LAST for m in models]
    last = [(m, c) for c in controllers if c in LAST for m in models]
    key = {m: i for i, m in enumerate(MODEL_ORDER)}
    return sorted(first, key=lambda p: key.get(p[0], 99)) + sorted(last, key=lambda p: key.get(p[0], 99))


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.4g}"


def write_page(models, controllers, out_dir: Path) -> Path:
    """docs/results/tune_all.md from the gains files in ``out_dir`` (and the builder's refusals)."""
    timings = _read_json(out_dir / TIMINGS) or {}
    lines = [f"<!-- written by: PYTHONPATH=. python experiments/tune_all.py (commit {commit()}); the table is read "
             "from the gains files in examples/gains/ -->", "",
             "# Tuned gains of every shipped model x controller (equal budget, 10 s horizon)", "",
             f"Every study: `fjr tune MODEL --controller NAME --budget {BUDGET} --seed {SEED} --duration "
             f"{DURATION:g} --out examples/gains/MODEL_NAME.json` (TPE, one worker; trial 0 is the default gains), "
             "on the nominal model at the run builder's control rate and torque rating. The objective, the same for "
             "every pair, is in each file's `objective` key. Objective values are in rad: max |z1| over t >= the "
             "window start, + 1 rad x the fraction of control periods at the rating; a diverged trial scores >= 10.",
             "", "| model | controller | dt [s] | window from [s] | objective: defaults | objective: best | best "
             "trial | best: max abs z1 [rad] | best: saturation | best trial's outcome | study wall [s] | load "
             "average (1 min) |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    refused, missing = [], []
    for model, controller in _order(models, controllers):
        rec = _read_json(out_dir / f"{model}_{controller}.json")
        if rec is None:
            why = refusal(model, controller)
            (refused if why else missing).append((model, controller, why))
            continue
        a = rec.get("best_attrs", {})
        t = timings.get(f"{model}/{controller}", {})
        la = t.get("load_average")
        lines.append(f"| {model} | {controller} | {rec['dt']:g} | {rec['transient']:g} | {_fmt(rec['default_value'])}"
                     f" | {_fmt(rec['value'])} | {rec['best_trial']} | {_fmt(a.get('max_abs_error'))} | "
                     f"{_fmt(a.get('saturation'))} | {a.get('reason', '-')} | {_fmt(t.get('wall_s'))} | "
                     f"{'-' if la is None else f'{la[0]:.1f}'} |")
    if refused:
        lines += ["", "Refused by the run builder at the model's defaults (no study, no file):", ""]
        lines += [f"- {m} / {c}: `{why}`" for m, c, why in refused]
    if missing:
        lines += ["", "Not tuned yet (rerun the script; it skips the files that exist): "
                  + ", ".join(f"{m} / {c}" for m, c, _ in missing) + "."]
    lines += ["", "Wall times are measurements on this machine's 2 cores shared with other jobs (upper bounds), "
              "from examples/gains/timings.json; the gains files do not depend on them.", ""]
    from fjr_mujoco.result import write_text
    write_text(PAGE, "\n".join(lines))
    return PAGE


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def main(argv: list[str] | None = None) -> int:
    from fjr_mujoco.robot import available_models
    from fjr_mujoco.run import CONTROLLERS
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--models", nargs="+", default=None, help="default: every shipped model")
    p.add_argument("--controllers", nargs="+", default=None, help="default: every controller")
    p.add_argument("--force", action="store_true", help="retune pairs whose gains file exists (their study deleted)")
    p.add_argument("--jobs", type=int, default=1, help="studies at once (each one worker; default 1)")
    p.add_argument("--out-dir", default=str(GAINS_DIR), help="gains folder (default examples/gains)")
    p.add_argument("--page-only", action="store_true", help="only rewrite docs/results/tune_all.md")
    a = p.parse_args(argv)
    models = a.models or available_models()
    controllers = a.controllers or list(CONTROLLERS)
    out_dir = Path(a.out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    if not a.page_only:
        todo = _order(models, controllers)
        tpath = out_dir / TIMINGS
        with ProcessPoolExecutor(max_workers=max(1, a.jobs)) as ex:
            # submitted in order; with --jobs 1 they also run in order (backstepping last)
            futs = [ex.submit(tune_one, m, c, str(out_dir), a.force) for m, c in todo]
            for fut in as_completed(futs):
                r = fut.result()
                print(f"tune_all: {r['model']} / {r['controller']}: {r['status']}"
                      + (f" in {r['wall_s']:.0f} s (load {r['load_average'][0]:.1f})" if "wall_s" in r else "")
                      + (f" ({r['note']})" if "note" in r else ""), flush=True)
                if r["status"] == "tuned":
                    timings = _read_json(tpath) or {}
                    timings[f"{r['model']}/{r['controller']}"] = {"wall_s": r["wall_s"],
                                                                  "load_average": list(r["load_average"])}
                    from fjr_mujoco.result import write_json
                    write_json(tpath, dict(sorted(timings.items())))
    print(f"wrote {write_page(available_models(), list(CONTROLLERS), out_dir)}")  # every pair, whatever was run
    return 0


if __name__ == "__main__":
    sys.exit(main())
