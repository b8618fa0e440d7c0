"""The full like-for-like table (issue 23): every shipped model x controller, tuned gains, 50 paired samples.

Runs (resumably: a killed or partial run is completed by running the script again, finished pairs are reused)

    fjr compare --gains-dir examples/gains --pair C,pd_gravity ... --pair dsc,dsc_nonadaptive --out runs/compare_full

at fjr compare's like-for-like defaults: every controller of a model at the run builder's control rate and torque
rating, the same 50 samples of examples/specs/compare_default.toml (every joint perturbed; seed 0), 10 s runs,
each pair with its tuned gains from examples/gains/ (experiments/tune_all.py) or, where there is no file, its
stated defaults (the table's ``gains`` column says which). The paired differences are every controller against
PD + gravity, and the adaptive DSC against its frozen twin (dsc_nonadaptive).

It then writes docs/results/compare_full.md from the saved runs only (the table fjr compare recomputed from them,
copied with table.csv, pairs.csv and compare.json to docs/results/compare_full/; tests/test_compare.py checks
that the page's table is the table of those files), stamped with the command, the commit, the wall
time of every invocation that filled the folder and the load average. The page's hand-written "Reading" section is
kept when the script rewrites it.

    PYTHONPATH=. python experiments/compare_full.py [--models M ...] [--workers N] [--page-only]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from _pages import ROOT, commit, reading_section

OUT = ROOT / "runs" / "compare_full"
PAGE = ROOT / "docs" / "results" / "compare_full.md"
DATA = ROOT / "docs" / "results" / "compare_full"  # table.csv and pairs.csv, the page's numbers
FIGURE = ROOT / "docs" / "figures" / "compare_full.png"
WALL_LOG = "invocations.json"  # in OUT: each invocation's wall time [s], load averages, pairs it found done
BASELINE = "pd_gravity"


def pairs(controllers) -> list[str]:
    out = [f"{c},{BASELINE}" for c in controllers if c != BASELINE and BASELINE in controllers]
    if "dsc" in controllers and "dsc_nonadaptive" in controllers:
        out.append("dsc,dsc_nonadaptive")
    return out


def compare_argv(models, controllers, out: Path, workers: int) -> list[str]:
    argv = ["compare", "--gains-dir", "examples/gains", "--workers", str(workers), "--out", str(_rel(out))]
    if models is not None:
        argv += ["--models", *models]
    if controllers is not None:
        argv += ["--controllers", *controllers]
    for p in pairs(controllers or _all_controllers()):
        argv += ["--pair", p]
    return argv


def _all_controllers() -> list[str]:
    from fjr_mujoco.run import CONTROLLERS
    return list(CONTROLLERS)


def _rel(p: Path) -> Path:
    try:
        return p.resolve().relative_to(ROOT)
    except ValueError:
        return p


def _done_pairs(out: Path) -> int:
    return sum(1 for _ in (out / "runs").glob("*/*/status.json")) if (out / "runs").is_dir() else 0


def run(argv: list[str], out: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    found = _done_pairs(out)
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "fjr_mujoco.cli", *argv], cwd=ROOT, env=env)
    wall = time.perf_counter() - t0
    entry = {"argv": argv, "wall_s": wall, "load_average_start": list(load0),
             "load_average_end": list(os.getloadavg()), "pairs_found": found, "exit": proc.returncode,
             "commit": commit(), "finished": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    log = _read(out / WALL_LOG) or []
    from fjr_mujoco.result import write_json
    write_json(out / WALL_LOG, [*log, entry])
    return entry


def _read(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def sample_seconds(out: Path) -> dict[str, tuple[int, float]]:
    """Per model: the samples run and the sum of their wall times [s] (each sweep's wall_times.csv, measured in
    the worker: build and simulation), to say where the compute goes."""
    import csv
    per: dict[str, tuple[int, float]] = {}
    for f in sorted((out / "runs").glob("*/*/sweep/wall_times.csv")):
        model = f.parents[2].name
        with open(f) as fh:
            w = [float(r["wall_time_s"]) for r in csv.DictReader(fh)]
        n, t = per.get(model, (0, 0.0))
        per[model] = (n + len(w), t + sum(w))
    return per


def write_page(out: Path) -> Path:
    from fjr_mujoco.result import write_text
    log = _read(out / WALL_LOG) or []
    argv = log[-1]["argv"] if log else ["compare", "..."]
    table = (out / "table.md").read_text()
    DATA.mkdir(parents=True, exist_ok=True)
    for name in ("table.csv", "pairs.csv", "compare.json"):
        shutil.copyfile(out / name, DATA / name)
    FIGURE.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(out / "compare.png", FIGURE)
    walls = "; ".join(f"{e['wall_s'] / 60:.1f} min from {e['pairs_found']} pairs found done (load average "
                      f"{e['load_average_start'][0]:.1f} -> {e['load_average_end'][0]:.1f}, commit {e['commit']})"
                      for e in log)
    total = sum(e["wall_s"] for e in log) / 60
    ends = [time.mktime(time.strptime(e["finished"], "%Y-%m-%d %H:%M UTC")) for e in log]
    span = (max(ends) - min(t - e["wall_s"] for t, e in zip(ends, log, strict=True))) / 60 if log else 0.0
    from fjr_mujoco.robot import available_models
    conf = json.loads((out / "compare.json").read_text())["config"]
    models = [Path(m).stem for m in conf["models"]]
    absent = [m for m in available_models() if m not in models]
    lines = [f"<!-- written by: PYTHONPATH=. python experiments/compare_full.py, which ran fjr {' '.join(argv)} "
             f"(commit {commit()}); every number below is fjr compare's table recomputed from the saved runs, also in "
             "docs/results/compare_full/table.csv and pairs.csv -->", "",
             f"# {len(models)} models x {len(conf['controllers'])} controllers, like for like, with tuned gains "
             f"({conf['samples']} paired samples)", "",
             *([f"Shipped models not in this table: {', '.join(absent)} (the script without --models adds them, "
                "reusing every saved pair)."] + [""] if absent else []),
             f"Compute: {total:.1f} min of wall time summed over {len(log)} invocation(s) of the resumable command, "
             f"some of them at the same time on disjoint pairs, {span:.0f} min from the first start to the last end "
             f"(to the minute), on this machine's 2 cores shared with other jobs: upper bounds. The invocations: "
             f"{walls}.", "",
             "Gains: each pair's file in examples/gains/ (`fjr tune`, one budget and a 10 s horizon for every pair: "
             "[tune_all.md](tune_all.md)), tuned on the NOMINAL model; a pair without a file runs its stated "
             "defaults, as its `gains` column says.", "",
             "## Where the compute goes", "",
             "The samples' wall times summed per model (each sweep's wall_times.csv: a sample's build and "
             "simulation in its worker, on the shared machine), against the invocations' total above:", "",
             "| model | samples run | their wall time summed [min] |", "|---|---|---|",
             *(f"| {m} | {n} | {t / 60:.1f} |" for m, (n, t) in sample_seconds(out).items()), "",
             "## The table", "", table,
             "![max |z1| per controller and model, paired samples](../figures/compare_full.png)", "",
             *reading_section(PAGE)]  # last: the kept reading is everything after its heading
    write_text(PAGE, "\n".join(lines))
    return PAGE


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--models", nargs="+", default=None, help="default: every shipped model")
    p.add_argument("--controllers", nargs="+", default=None, help="default: every controller")
    p.add_argument("--workers", type=int, default=2, help="sweep worker processes (default 2, this machine's cores)")
    p.add_argument("--out", default=str(OUT), help="the compare folder (default runs/compare_full)")
    p.add_argument("--page-only", action="store_true", help="only rewrite the page from the saved runs")
    a = p.parse_args(argv)
    out = Path(a.out)
    if not a.page_only:
        e = run(compare_argv(a.models, a.controllers, out, a.workers), out)
        print(f"compare_full: {e['wall_s'] / 60:.1f} min (exit {e['exit']})")
    print(f"wrote {write_page(out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
