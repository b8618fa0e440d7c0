"""`fjr compare`: like for like and paired; every number in the table comes from a run saved beside it; a pair that
cannot run says why; gains files on sweep and compare."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from fjr_mujoco.cli import main
from fjr_mujoco.compare import CompareConfig, control_energy, gains_file_for, pair_spec, run_compare
from fjr_mujoco.errors import ConfigError
from fjr_mujoco.result import Result, metrics
from fjr_mujoco.stats import median, p90, paired_bootstrap, wilson_interval

ROOT = Path(__file__).resolve().parents[1]
SPEC = str(ROOT / "examples/specs/compare_default.toml")


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    """two_link_paper (1 kHz, rated: the builder's defaults), the default spec, 3 paired samples of 1.2 s."""
    out = tmp_path_factory.mktemp("compare")
    cfg = CompareConfig(models=("two_link_paper",), controllers=("dsc", "pd_gravity", "backstepping"), duration=1.2,
                        spec="default", samples=3, workers=1)
    rows = run_compare(cfg, out)
    return out, rows, cfg


def _table(out: Path, name: str = "table.csv") -> list[dict]:
    with open(out / name) as fh:
        return list(csv.DictReader(fh))


def _samples(out: Path, controller: str) -> list[dict]:
    from fjr_mujoco.sweep.store import load_records  # the sweep's records, one file per task (records/)
    return load_records(out / "runs/two_link_paper" / controller / "sweep")


def test_every_controller_runs_the_same_samples(compared):
    out, rows, cfg = compared
    recs = {c: _samples(out, c) for c in cfg.controllers}
    assert all(len(r) == 3 for r in recs.values())
    base = recs["dsc"]
    for c, r in recs.items():
        # the same index draws the same values (exact: the same spec, seed and nominal model, no arithmetic between)
        assert [x["index"] for x in r] == [0, 1, 2]
        assert [x["values"] for x in r] == [x["values"] for x in base], c
    # every joint is perturbed (the default spec's '*' entries), and the sweeps stored the same resolved spec
    names = set(base[0]["values"])
    for j in ("joint1", "joint2"):
        assert {f"{j}.stiffness", f"{j}.rotor_inertia", f"{j}.stiffness_cubic", f"{j}.rotor_friction"} <= names
    specs = {c: json.loads((out / "runs/two_link_paper" / c / "sweep/sweep.json").read_text())["spec"]
             for c in cfg.controllers}
    assert all(s == specs["dsc"] for s in specs.values())
    # like for like: the same physics step, control period and rating for every controller (the builder's defaults)
    table = _table(out)
    assert len({(r["dt"], r["control_period"], r["torque_limit"]) for r in table}) == 1
    assert table[0]["control_period"] == "0.001" and table[0]["torque_limit"] == "20 10"


def test_interval_columns_equal_the_stats_on_the_saved_samples(compared):
    out, rows, cfg = compared
    table = {r["controller"]: r for r in _table(out)}
    for c in cfg.controllers:
        recs = _samples(out, c)
        ok = [r for r in recs if r["status"] == "ok"]
        err = [r["metrics"]["max_abs_error"] if r["status"] == "ok" else math.inf for r in recs]
        row = table[c]
        lo, hi = wilson_interval(len(ok), len(recs))
        # repr() in the CSV round-trips floats exactly and the same functions compute them: equality, no tolerance
        assert int(row["successes"]) == len(ok) and int(row["samples"]) == 3
        assert float(row["success_lo"]) == lo and float(row["success_hi"]) == hi
        assert float(row["max_abs_error_p50"]) == median(err) and float(row["max_abs_error_p90"]) == p90(err)
        if ok:
            assert float(row["rms_torque_applied_p50"]) == float(np.median([r["metrics"]["rms_torque_applied"]
                                                                            for r in ok]))
    pairs = _table(out, "pairs.csv")
    assert [(p["a"], p["b"]) for p in pairs] == [("dsc", "pd_gravity")]  # the default pair
    a, b = _samples(out, "dsc"), _samples(out, "pd_gravity")
    both = [(x, y) for x, y in zip(a, b, strict=True) if x["status"] == "ok" and y["status"] == "ok"]
    assert int(pairs[0]["both_ok"]) == len(both)
    if len(both) >= 2:
        d = paired_bootstrap([x["metrics"]["max_abs_error"] for x, _ in both],
                             [y["metrics"]["max_abs_error"] for _, y in both], statistic="median",
                             estimand="statistic_of_differences", n_resamples=9999, seed=0)
        # the same seeded resampling of the same numbers: equal to the last bit
        assert float(pairs[0]["difference"]) == d.estimate
        assert float(pairs[0]["low"]) == d.low and float(pairs[0]["high"]) == d.high


def test_known_small_case_wilson_and_bootstrap():
    # hand-computed: 3 of 4 at 95 % (z = 1.959964, z^2 = 3.8415): centre (0.75 + z^2/8) / (1 + z^2/4) = 0.6275,
    # half-width z sqrt(0.75 * 0.25 / 4 + z^2/64) / (1 + z^2/4) = 0.3269: [0.3006, 0.9544]; to the 4 digits
    # computed by hand (abs 1e-4)
    lo, hi = wilson_interval(3, 4)
    assert lo == pytest.approx(0.3006, abs=1e-4) and hi == pytest.approx(0.9544, abs=1e-4)
    # a median next to a diverged (inf) sample is the finite middle value, not inf (numpy's lerp gives NaN there)
    assert median([0.703, 0.741, math.inf]) == 0.741 and p90([1.0] * 9 + [math.inf]) == math.inf
    # constant paired differences: the interval is the point itself (no spread), exactly
    d = paired_bootstrap([2.0, 3.0, 4.0], [1.0, 2.0, 3.0], estimand="statistic_of_differences")
    assert (d.estimate, d.low, d.high) == (1.0, 1.0, 1.0)


def test_knowledge_column_comes_from_the_classes(compared):
    from fjr_mujoco.controllers import BASELINES
    from fjr_mujoco.controllers.backstepping import BacksteppingController
    from fjr_mujoco.controllers.dsc import DSCController
    from fjr_mujoco.design import BoundDesign
    from fjr_mujoco.tuning import BacksteppingSuggestion, LawSuggestion
    out, rows, cfg = compared
    table = {r["controller"]: r["knowledge"] for r in _table(out)}
    pd_cls, pd_gains = BASELINES["pd_gravity"]
    assert table["pd_gravity"] == f"gain rule: {pd_gains.rule_reads}; law: {pd_cls.model_reads}"
    # on a rated arm at 1 kHz the DSC variant carries the real-drive elements (run.DRIVE_TERMS "spring_bias"): its
    # law then reads K and the rating, as its options state (DSCOptions.reads)
    from fjr_mujoco.controllers.dsc import DSCOptions
    drive = DSCOptions(spring_feedforward=(1.0,), bias_gain=1.0, saturation_freeze=(1.0,)).reads()
    assert drive == "K (spring torque feed-forward), the torque rating"
    # two_link_paper's default run takes the shipped nominal-model search's knobs (examples/designs/): said too
    from fjr_mujoco.rule_search import READS
    assert table["dsc"] == (f"gain rule: {LawSuggestion.rule_reads}; bounds: {BoundDesign.model_reads}; "
                            f"knobs: {READS}; law: {drive}; its bounds phi0, phi1, phi2")
    # backstepping's rule variant carries the same elements there (docs/theory/derivations.md, "Real-drive elements
    # for backstepping"): its law reads K and the rating too (BacksteppingOptions.reads, the same words)
    from fjr_mujoco.controllers.backstepping import BacksteppingOptions
    assert BacksteppingOptions(spring_feedforward=(1.0,), bias_gain=1.0, saturation_freeze=(1.0,)).reads() == drive
    assert table["backstepping"] == (f"gain rule: {BacksteppingSuggestion.rule_reads}; bounds: "
                                     f"{BoundDesign.model_reads}; law: {drive}; {BacksteppingController.model_reads}")
    # the DSC variants' rule reads M and K, their law none of the model; PD + gravity's law reads h(q)
    assert "M(q), K" in LawSuggestion.rule_reads and DSCController.model_reads.startswith("none")
    assert "h(q)" in pd_cls.model_reads
    # every registered controller declares what its law and its default-gain rule read
    for name, (cls, gains_cls) in BASELINES.items():
        assert cls.model_reads, name
        if name != "dsc_nonadaptive":  # its gains come from the DSC rule (a suggestion), like dsc's
            assert gains_cls.rule_reads, name


def test_tables_are_byte_reproducible(compared, tmp_path):
    out, rows, cfg = compared
    # rerun into a copy of the folder: every pair is resumed (kept): identical files
    import shutil
    again = tmp_path / "again"
    shutil.copytree(out, again)
    run_compare(cfg, again)
    for f in ("table.csv", "table.md", "pairs.csv"):
        assert (again / f).read_bytes() == (out / f).read_bytes(), f


def test_table_numbers_equal_the_saved_runs(compared):
    out, rows, cfg = compared
    dsc = next(r for r in _table(out) if r["controller"] == "pd_gravity")
    r = Result.load(out / "runs/two_link_paper/pd_gravity/nominal.npz")
    m = metrics(r, t_transient=0.3)  # the default window of a 1.2 s run: min(5 s, 1.2 s / 4)
    assert float(dsc["nominal_max_abs_error"]) == m["max_abs_error"]  # repr() round-trips: equality
    assert float(dsc["nominal_control_energy"]) == control_energy(r)
    md = (out / "table.md").read_text()
    assert "| two_link_paper | pd_gravity | stated defaults |" in md
    assert "Every controller of a model ran at the same physics step, control period, rating and gain source." in md
    assert (out / "compare.png").stat().st_size > 0


def test_unaffordable_pair_is_listed_not_run(tmp_path, capsys):
    rc = main(["compare", "--models", "single_link", "--controllers", "dsc", "--duration", "1", "--max-steps", "10",
               "--spec", "none", "--out", str(tmp_path)])
    # no pair could run: the table is still written, saying why, but the command fails with one line (exit 2)
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "none of the 1 pair(s) could run" in err
    md = (tmp_path / "table.md").read_text()
    assert "not run: needs dt = 0.001 s: 1e+03 steps for 1 s (over the budget of 10 steps)" in md


def test_compare_refuses_unknown_controller_before_running(tmp_path, capsys):
    rc = main(["compare", "--controllers", "pid", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and "controller 'pid' is unknown" in err and err.count("\n") == 1


# ---- gains files on sweep and compare ------------------------------------------------------------------------
def _gains_file(path: Path, gains: dict, *, model="single_link", controller="pd_gravity") -> Path:
    from fjr_mujoco.tune import write_gains_file
    rec = {"model": model, "controller": controller, "objective": "test", "budget": 0, "seed": 0,
           "command": "written by the test", "gains": gains, "value": 0.0}
    return write_gains_file(path, rec)


def test_gains_file_round_trip_on_sweep_and_compare(tmp_path):
    gfile = _gains_file(tmp_path / "pd.json", {"kp": 7.5, "kd": 1.25})
    spec = tmp_path / "k.toml"
    spec.write_text('[parameters]\njoint1.stiffness = {dist = "uniform_rel", range = 0.1}\n')
    rc = main(["sweep", str(spec), "--model", "single_link", "--controller", "pd_gravity", "--samples", "1",
               "--duration", "0.5", "--workers", "1", "--no-figures", "--no-progress", "--gains-file", str(gfile),
               "--out", str(tmp_path / "sweep")])
    assert rc == 0
    ident = json.loads((tmp_path / "sweep/sweep.json").read_text())
    assert ident["gain"] == [["kd", 1.25], ["kp", 7.5]]  # the file's gains are the sweep's nominal gains, exactly
    rc = main(["compare", "--models", "single_link", "--controllers", "pd_gravity", "dsc", "--duration", "0.5",
               "--spec", "none", "--gains-file", f"pd_gravity={gfile}", "--out", str(tmp_path / "cmp")])
    assert rc == 0
    r = Result.load(tmp_path / "cmp/runs/single_link/pd_gravity/nominal.npz")
    assert r.meta["run"]["spec"]["gain"] == [["kd", 1.25], ["kp", 7.5]]
    table = {row["controller"]: row for row in _table(tmp_path / "cmp")}
    assert table["pd_gravity"]["gains"] == f"tuned: {gfile}" and table["dsc"]["gains"] == "stated defaults"
    assert "the gains differs between controllers" in (tmp_path / "cmp/table.md").read_text()


@pytest.mark.parametrize("command", ["sweep", "compare"])
def test_bad_gains_file_is_one_line_naming_file_and_key(tmp_path, capsys, command):
    bad_key = _gains_file(tmp_path / "bad_key.json", {"kp": 7.5, "c1": 2.0})
    bad_value = _gains_file(tmp_path / "bad_value.json", {"kp": -1.0})
    not_json = tmp_path / "not.json"
    not_json.write_text("{kp = 1")
    spec = tmp_path / "k.toml"
    spec.write_text('[parameters]\njoint1.stiffness = {dist = "uniform_rel", range = 0.1}\n')
    cases = [(bad_key, f"--gains-file {bad_key}: unknown gain 'c1' for controller 'pd_gravity'"),
             (bad_value, f"--gains-file {bad_value}: .*kp must be > 0"),
             (not_json, f"--gains-file {not_json}: not JSON"),
             (tmp_path / "missing.json", f"--gains-file {tmp_path / 'missing.json'}: cannot read it")]
    for path, msg in cases:
        if command == "sweep":
            argv = ["sweep", str(spec), "--model", "single_link", "--controller", "pd_gravity", "--samples", "1",
                    "--gains-file", str(path), "--out", str(tmp_path / "s")]
        else:
            argv = ["compare", "--models", "single_link", "--controllers", "pd_gravity", "--spec", "none",
                    "--gains-file", f"pd_gravity={path}", "--out", str(tmp_path / "c")]
        rc = main(argv)
        err = capsys.readouterr().err
        assert rc == 2 and err.count("\n") == 1, (path, err)
        import re
        assert re.search(msg, err), (msg, err)
        assert not (tmp_path / "c" / "runs").exists()  # refused before any run
    with pytest.raises(ConfigError, match="controller 'dsc' is not compared"):
        CompareConfig(models=("single_link",), controllers=("pd_gravity",), gains_files=(("dsc", "x.json"),))


def test_default_spec_resolves_on_every_joint_with_model_relative_ranges():
    from fjr_mujoco.robot import load_robot
    from fjr_mujoco.sweep import load_spec, resolve
    two = resolve(load_spec(SPEC), load_robot("two_link_paper")).parameters
    # 'of' scales by the nominal of the named parameter: k3 up to 100 K (K = 5 N m/rad), friction up to 2 % of
    # the rating (20 and 10 N m), payload up to half the last link's mass; exact products of two stored floats
    assert two["joint1.stiffness_cubic"].args["high"] == 100.0 * 5.0
    assert two["joint2.rotor_friction"].args["high"] == 0.02 * 10.0
    assert two["payload.mass"].args["high"] == 0.5 * load_robot("two_link_paper").model.body_mass[
        load_robot("two_link_paper").link_body[-1]]
    one = resolve(load_spec(SPEC), load_robot("single_link")).parameters
    # the single link has no rating: its friction is fixed at 0, and the resolved spec says why
    assert one["joint1.rotor_friction"].kind == "fixed" and one["joint1.rotor_friction"].args["value"] == 0.0
    assert "not finite" in one["joint1.rotor_friction"].args["scaled_by"]


def test_gains_dir_gives_each_pair_its_own_file(tmp_path):
    d = tmp_path / "gains"
    d.mkdir()
    own = _gains_file(d / "single_link_pd_gravity.json", {"kp": 7.5, "kd": 1.25})
    other = _gains_file(d / "two_link_paper_pd_gravity.json", {"kp": 3.0}, model="two_link_paper")
    cfg = CompareConfig(models=("single_link", "two_link_paper"), controllers=("pd_gravity", "dsc"), spec=None,
                        gains_dir=str(d))
    # the file named after the model AND the controller; no file: the stated defaults
    assert gains_file_for(cfg, "single_link", "pd_gravity") == str(own)
    assert gains_file_for(cfg, "two_link_paper", "pd_gravity") == str(other)
    assert gains_file_for(cfg, "single_link", "dsc") is None
    assert dict(pair_spec(cfg, "single_link", "pd_gravity").gain) == {"kp": 7.5, "kd": 1.25}
    assert dict(pair_spec(cfg, "two_link_paper", "pd_gravity").gain) == {"kp": 3.0}
    assert pair_spec(cfg, "single_link", "dsc").gain == ()
    # a --gains-file of the controller wins over the folder, for every model
    single = _gains_file(tmp_path / "pd.json", {"kp": 2.0})
    both = CompareConfig(models=("single_link",), controllers=("pd_gravity",), spec=None, gains_dir=str(d),
                         gains_files=(("pd_gravity", str(single)),))
    assert gains_file_for(both, "single_link", "pd_gravity") == str(single)
    with pytest.raises(ConfigError, match="--gains-dir .*nowhere: not a folder"):
        CompareConfig(models=("single_link",), controllers=("dsc",), gains_dir=str(tmp_path / "nowhere"))
    rc = main(["compare", "--models", "single_link", "--controllers", "pd_gravity", "dsc", "--duration", "0.3",
               "--spec", "none", "--gains-dir", str(d), "--out", str(tmp_path / "cmp")])
    table = {row["controller"]: row for row in _table(tmp_path / "cmp")}
    assert rc == 0 and table["pd_gravity"]["gains"] == f"tuned: {own}" and table["dsc"]["gains"] == "stated defaults"


def _stamp(path: Path) -> tuple[int, int]:
    st = path.stat()  # every file is written by an atomic rename: a rewrite changes the inode and the mtime
    return st.st_ino, st.st_mtime_ns


def test_a_rerun_reuses_the_saved_pairs_and_redoes_only_a_changed_or_unfinished_one(tmp_path):
    d = tmp_path / "gains"
    d.mkdir()
    gfile = _gains_file(d / "single_link_pd_gravity.json", {"kp": 7.5, "kd": 1.25})
    cfg = CompareConfig(models=("single_link",), controllers=("pd_gravity", "dsc"), duration=0.3, samples=2,
                        workers=1, gains_dir=str(d))
    out = tmp_path / "cmp"
    run_compare(cfg, out)
    runs = out / "runs/single_link"
    files = [runs / c / f for c in cfg.controllers for f in ("nominal.npz", "sweep/sweep.json")]
    before = {f: _stamp(f) for f in files}
    table = (out / "table.csv").read_bytes()
    run_compare(cfg, out)  # nothing changed: nothing rerun, the same table
    assert {f: _stamp(f) for f in files} == before
    assert (out / "table.csv").read_bytes() == table
    # a pair killed before its status was saved is redone; the other is kept
    (runs / "dsc/status.json").unlink()
    run_compare(cfg, out)
    assert _stamp(runs / "dsc/nominal.npz") != before[runs / "dsc/nominal.npz"]
    assert _stamp(runs / "pd_gravity/nominal.npz") == before[runs / "pd_gravity/nominal.npz"]
    assert (out / "table.csv").read_bytes() == table  # bit-reproducible runs: the same numbers
    # new content in a gains file changes its pair's key: that pair is rerun, samples included, with the new gains
    _gains_file(gfile, {"kp": 5.0, "kd": 1.25})
    run_compare(cfg, out)
    assert _stamp(runs / "pd_gravity/nominal.npz") != before[runs / "pd_gravity/nominal.npz"]
    assert Result.load(runs / "pd_gravity/nominal.npz").meta["run"]["spec"]["gain"] == [["kd", 1.25], ["kp", 5.0]]
    assert json.loads((runs / "pd_gravity/sweep/sweep.json").read_text())["gain"] == [["kd", 1.25], ["kp", 5.0]]


def test_the_full_table_page_is_the_table_of_its_saved_csv():
    """docs/results/compare_full.md holds fjr compare's table of docs/results/compare_full/table.csv and pairs.csv
    (copied from the saved runs' folder by experiments/compare_full.py; that the csv equals the saved runs is
    test_table_numbers_equal_the_saved_runs' and test_interval_columns_equal_the_stats_on_the_saved_samples'
    claim): no number of the page is typed by hand."""
    from fjr_mujoco.compare import read_rows_csv, rows_markdown
    data = ROOT / "docs/results/compare_full"
    page = (ROOT / "docs/results/compare_full.md").read_text()
    conf = json.loads((data / "compare.json").read_text())["config"]
    tl = conf["torque_limit"]
    cfg = CompareConfig(models=tuple(conf["models"]), controllers=tuple(conf["controllers"]),
                        duration=conf["duration"], spec=conf["spec"], samples=conf["samples"], seed=conf["seed"],
                        control_rate=conf["control_rate"], torque_limit=tl if isinstance(tl, str) else tuple(tl),
                        pairs=tuple(tuple(p) for p in conf["pairs"]))
    rows = read_rows_csv((data / "table.csv").read_text())
    prs = read_rows_csv((data / "pairs.csv").read_text())
    assert cfg.samples >= 50 and len(rows) == len(cfg.models) * len(cfg.controllers)
    assert rows_markdown(rows, cfg, prs) in page
    # one number changed (the first finite median, by 10 %: a 3-digit table shows it) is no longer the page's table
    i = next(k for k, r in enumerate(rows) if r["max_abs_error_p50"] not in (None, math.inf))
    rows[i]["max_abs_error_p50"] *= 1.1
    assert rows_markdown(rows, cfg, prs) not in page


def test_default_task_batch_splits_a_pairs_samples_evenly_over_the_workers():
    base = {"models": ("single_link",), "controllers": ("dsc",), "spec": None}
    # 50 samples on 2 workers: ceil(50 / 4) = 13 a task (2 rounds of 13, against 16 + 16 and 16 + 2 at 16)
    assert CompareConfig(**base, samples=50, workers=2).task_batch == 13
    assert CompareConfig(**base, samples=50, workers=1).task_batch == 16  # capped at MAX_BATCH
    assert CompareConfig(**base, samples=3, workers=4).task_batch == 1
    assert CompareConfig(**base, samples=50, workers=2, batch=5).task_batch == 5  # an explicit --batch wins
    with pytest.raises(ConfigError, match="--batch must be a whole number >= 1, got 0"):
        CompareConfig(**base, batch=0)
