"""`fjr compare`: every number in the table comes from a run saved beside it; a pair that cannot run says why."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from fjr_mujoco.cli import main
from fjr_mujoco.compare import CompareConfig, control_energy, run_compare
from fjr_mujoco.result import Result, metrics

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare")
    cfg = CompareConfig(models=("single_link",), controllers=("dsc", "backstepping"), duration=1.2,
                        spec=str(ROOT / "examples/specs/moderate_uncertainty.toml"), samples=2, workers=1)
    rows = run_compare(cfg, out)
    return out, rows


def test_table_numbers_equal_the_saved_runs(compared):
    out, rows = compared
    with open(out / "table.csv") as fh:
        table = {r["controller"]: r for r in csv.DictReader(fh)}
    dsc = table["dsc"]
    r = Result.load(out / "runs/single_link/dsc/nominal.npz")
    m = metrics(r, t_transient=0.3)  # the default window of a 1.2 s run: min(5 s, 1.2 s / 4)
    # repr() in the CSV round-trips floats exactly: equality, not a tolerance
    assert float(dsc["max_abs_error"]) == m["max_abs_error"]
    assert float(dsc["rms_torque"]) == m["rms_torque"]
    assert float(dsc["control_energy"]) == control_energy(r)
    samples = [json.loads(p.read_text()) for p in sorted((out / "runs/single_link/dsc/sweep/samples").glob("*.json"))]
    ok = [s["metrics"]["max_abs_error"] for s in samples if s["status"] == "ok"]
    assert int(dsc["perturbed_samples"]) == 2
    assert float(dsc["perturbed_success_rate"]) == len(ok) / 2
    if ok:
        assert float(dsc["perturbed_max_abs_error_p50"]) == float(np.median(ok))


def test_a_pair_that_fails_says_why(compared):
    out, rows = compared
    md = (out / "table.md").read_text()
    bs = next(r for r in rows if r["controller"] == "backstepping")
    # the paper's backstepping gains on the single link diverge at dt = 1 ms (README, measured ~1 s)
    assert bs["status"] == "diverged" and "diverged at t =" in bs["note"]
    assert "| single_link | backstepping |" in md and "diverged: diverged at t =" in md
    assert (out / "compare.png").stat().st_size > 0


def test_unaffordable_pair_is_listed_not_run(tmp_path, capsys):
    rc = main(["compare", "--models", "single_link", "--controllers", "dsc", "--duration", "1", "--max-steps", "10",
               "--out", str(tmp_path)])
    # no pair could run: the table is still written, saying why, but the command fails with one line (exit 2)
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "none of the 1 pair(s) could run" in err
    md = (tmp_path / "table.md").read_text()
    assert "not run: needs dt = 0.001 s: 1e+03 steps for 1 s (over the budget of 10 steps)" in md


def test_compare_refuses_unknown_controller_before_running(tmp_path, capsys):
    rc = main(["compare", "--controllers", "pid", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and "controller 'pid' is unknown" in err and err.count("\n") == 1
