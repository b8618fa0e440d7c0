"""Sweeps: specs, reproducibility, the paper's case b as a spec, boundedness, resume after SIGKILL, Dask."""

import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fjr_mujoco.controllers import DSCController
from fjr_mujoco.errors import ConfigError
from fjr_mujoco.paper import paper_bounds, paper_case
from fjr_mujoco.reference import Sinusoid
from fjr_mujoco.robot import load_robot
from fjr_mujoco.run import RunSpec
from fjr_mujoco.simulate import simulate
from fjr_mujoco.sweep import SweepConfig, load_spec, parse_spec, resolve, run_sweep, sample, simulate_sample

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))
from two_link_inline import TWO_LINK_XML  # noqa: E402

REL10 = {"dist": "uniform_rel", "range": 0.1}
MODERATE = {"parameters": {
    "joint1": {"stiffness": REL10, "link_mass_scale": REL10, "motor_damping": REL10,
               "link_damping": {"dist": "uniform", "low": 0.0, "high": 0.1}},
    "joint2": {"stiffness": REL10, "link_mass_scale": REL10, "rotor_inertia": REL10,
               "f1_cos": {"dist": "normal", "mean": 0.0, "std": 0.05}},
    "payload": {"mass": {"dist": "uniform", "low": 0.0, "high": 0.1}},
}}


@pytest.fixture(scope="module")
def two_link_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("model") / "two_link_inline.xml"
    p.write_text(TWO_LINK_XML)
    return str(p)


def test_case_b_spec_equals_paper_case_b():
    cfg = SweepConfig(run=RunSpec.from_options("single_link", duration=2.0, bounds="paper"),
                      spec=resolve(load_spec(ROOT / "examples/specs/paper_case_b.toml"),
                                                        load_robot("single_link")))
    r = simulate_sample(cfg, 0)
    pc = paper_case("b")
    ref = simulate(pc.robot, DSCController(1, paper_bounds("b")), Sinusoid(1, phase=np.zeros(1)), duration=2.0,
                   disturbance=pc.disturbance)
    assert r.time.size == ref.time.size == 2000
    for k in ref.signals:  # the same model, disturbance and law: equal to round-off (1e-12, the bound)
        np.testing.assert_allclose(r[k], ref[k], rtol=0, atol=1e-12, err_msg=k)


def test_samples_reproducible_and_in_range(two_link_path):
    spec = resolve(parse_spec(MODERATE), load_robot(two_link_path))
    a, b, c = sample(spec, 7, 3), sample(spec, 7, 3), sample(spec, 7, 4)
    assert a == b and a != c
    k0 = spec.parameters["joint1.stiffness"].args["nominal"]
    assert k0 == 5.0  # nominal read from the model
    xs = [sample(spec, 7, i)["joint1.stiffness"] for i in range(50)]
    assert min(xs) >= 4.5 and max(xs) <= 5.5  # uniform_rel 0.1 of K = 5


@pytest.mark.parametrize(("data", "match"), [
    ({"parameters": {"joint1.stiffnes": 1.0}}, r"unknown parameter 'stiffnes'"),
    ({"parameters": {"gain.c9": 1.0}}, r"unknown gain 'c9'"),
    ({"parameters": {"joint1.stiffness": {"dist": "uniform_rel", "range": -0.2}}}, r"'range' must be >= 0, got -0.2"),
    ({"parameters": {"joint1.stiffness": {"dist": "gauss", "std": 1}}}, r"unknown distribution 'gauss'; choose"),
    ({"parameters": {"joint1.stiffness": {"dist": "normal", "mean": float("nan"), "std": 1}}},
     r"'mean' must be finite, got nan"),
    ({"parameters": {"joint1.stiffness": {"dist": "uniform", "low": 1}}}, r"'uniform' needs high"),
    ({"parameters": {"joint1.stiffness": {"dist": "choice", "values": []}}}, r"non-empty list"),
    ({"parameter": {}}, r"unknown top-level key\(s\) parameter"),
])
def test_invalid_specs_refused(data, match):
    with pytest.raises(ConfigError, match=match):
        resolve(parse_spec(data, "bad.toml"), load_robot("single_link"))


def test_nan_in_toml_refused(tmp_path):
    p = tmp_path / "nan.toml"
    p.write_text('[parameters]\njoint1.stiffness = {dist = "uniform_rel", range = nan}\n')
    with pytest.raises(ConfigError, match=r"nan.toml: parameter 'joint1.stiffness': 'range' must be finite"):
        load_spec(p)


def test_invalid_sample_recorded(tmp_path):
    """A sampled value that makes the model unphysical is a row with status 'invalid' naming it, not a crash."""
    spec = parse_spec({"parameters": {"joint1.link_mass_scale": {"dist": "uniform", "low": -1.0, "high": -0.5}}})
    cfg = SweepConfig(run=RunSpec.from_options("single_link", duration=0.1, transient=0.0), spec=spec)
    s = run_sweep(cfg, 2, tmp_path, executor=ThreadPoolExecutor(1), progress=False, figures=False)
    assert s["invalid"] == 2 and s["success_rate"] == 0.0
    assert "joint1.link_mass_scale" in s["invalid_examples"][0] and "must be > 0, got -" in s["invalid_examples"][0]


def _bounded_sweep(model: str, out: Path, n: int = 20):
    cfg = SweepConfig(run=RunSpec.from_options(model, duration=3.0, transient=1.0), spec=parse_spec(MODERATE), seed=1)
    s = run_sweep(cfg, n, out, workers=2, progress=False, figures=False)
    return s


def test_two_link_inline_sweep_bounded(two_link_path, tmp_path):
    """20 samples of +-10 % drive/link parameters, a payload and f1 = a cos q1 keep every 3 s run bounded.

    The Sec. 5 gains and placeholder bounds are tuned for the single link; 3 s from initial="reference" is what
    this test claims, nothing longer.
    """
    s = _bounded_sweep(two_link_path, tmp_path)
    assert s["ok"] == 20 and s["diverged"] == 0
    assert s["max_abs_error_total"]["max"] < 0.05  # rad; nominal is 0.012 rad, so 4x margin for the perturbations
    assert s["peak_torque"]["max"] < 1e3  # N m; nominal 240 N m (the DSC's high gain), far from runaway 1e8


def test_two_link_planar_sweep_bounded(tmp_path):
    """20 moderate perturbations of models/two_link_planar stay bounded under the DSC with the tuning rule.

    The printed gains diverge on this arm within 15 ms even unperturbed (tests/test_multilink_tracking.py), so the
    sweep uses --gains suggested: fjr_mujoco.tuning's rule applied once to the NOMINAL design, its time step
    (3.4e-5 s) for every sample, initial state "consistent". 1 s per sample keeps the test short; the claim is
    boundedness and the rule's quasi-static error (about 0.24 A, A = 0.5 rad: tests/test_multilink_tracking.py),
    so the bound on max|z1| after 0.5 s is 0.3 A = 0.15 rad (measured 0.102..0.104 rad over the 20 samples, peak
    torque 750..1940 N m in the first milliseconds).
    """
    # the printed law's rule at its own step, control at every step and no motor limit: the setting this claim was
    # measured in (the arm's default since issue 22 is 1 kHz at its rating, where the rule's step is not available)
    cfg = SweepConfig(run=RunSpec.from_options("two_link_planar", duration=1.0, transient=0.5, gains="suggested",
                                               initial="consistent", control_rate=float("inf"), torque_limit="none"),
                      spec=parse_spec(MODERATE), seed=1)
    s = run_sweep(cfg, 20, tmp_path, workers=2, progress=False, figures=False)
    assert s["ok"] == 20 and s["diverged"] == 0 and s["invalid"] == 0
    assert s["max_abs_error"]["max"] < 0.3 * 0.5


def test_design_box_reaches_the_nominal_design_and_the_sweep_identity(tmp_path):
    """--design-box: the nominal bounds and the rule's gains come from the workspace box (three_link [-1, 1]:
    the rule's time step rises from 3.4e-7 s to 1.7e-6 s, at least 3 times), the box is part of the identity a
    resumed sweep must match, and a sweep without the option keeps the identity it had before the option
    existed (no design_box key)."""
    from fjr_mujoco.sweep import nominal_plan
    # control at every step, so the physics step is the rule's (at a control rate it is the spring modes')
    whole = SweepConfig(run=RunSpec.from_options("three_link", gains="suggested", duration=1e-3,
                                                 control_rate=float("inf")), spec=parse_spec({}))
    dt_whole = nominal_plan(whole).dt
    dt_box = nominal_plan(whole.with_run(design_box=(-1.0, 1.0))).dt
    assert dt_box > 3 * dt_whole
    base = SweepConfig(run=RunSpec.from_options("two_link_paper", duration=0.5, transient=0.2, gains="suggested",
                                                initial="consistent"), spec=parse_spec(MODERATE), seed=1)
    assert "design_box" not in base.identity()
    boxed = base.with_run(design_box=(-1.0, 1.0))
    assert boxed.identity()["design_box"] == [-1.0, 1.0]
    s = run_sweep(boxed, 2, tmp_path, workers=1, progress=False, figures=False)
    assert s["ok"] == 2
    with pytest.raises(ConfigError, match="design_box"):
        run_sweep(base, 2, tmp_path, workers=1, progress=False, figures=False)


def test_x3_law_reaches_the_nominal_plan_and_the_identity():
    """--x3-law (backstepping's variant) reaches the nominal plan the samples perturb, is part of the identity a
    resumed sweep must match, and a sweep without it keeps its old identity (no x3_law key)."""
    from fjr_mujoco.sweep import nominal_plan
    base = SweepConfig(run=RunSpec.from_options("two_link_planar", controller="backstepping", duration=1e-2),
                       spec=parse_spec({}))
    assert "x3_law" not in base.identity()
    assert nominal_plan(base).bs_options.x3_law == "feedforward_scaled"  # the arms' default, as fjr run
    sc = base.with_run(x3_law="scaled")
    assert sc.identity()["x3_law"] == "scaled" and nominal_plan(sc).bs_options.x3_law == "scaled"


def test_rule_knobs_reach_the_nominal_plan_and_the_identity():
    """The DSC rule's link bandwidth and bias rate (fjr_mujoco/rule_search.py's choice) reach the nominal plan the
    samples perturb and the identity; a sweep without them keeps its old identity (no such keys)."""
    from fjr_mujoco.sweep import nominal_plan
    base = SweepConfig(run=RunSpec.from_options("two_link_planar", duration=1e-2), spec=parse_spec({}))
    assert "link_bandwidth" not in base.identity() and "bias_rate" not in base.identity()
    knobs = base.with_run(link_bandwidth=40.0, bias_rate=10.0)
    plan = nominal_plan(knobs)
    assert knobs.identity()["link_bandwidth"] == 40.0 and knobs.identity()["bias_rate"] == 10.0
    assert plan.suggestion.bandwidth == 40.0 and plan.spec.dsc.bias_rate == 10.0
    assert nominal_plan(base).suggestion.bandwidth != 40.0


def _cli(out: Path, seed: int = 0, samples: int = 10, batch: int = 16) -> list[str]:
    return [sys.executable, "-m", "fjr_mujoco.cli", "sweep", str(ROOT / "examples/specs/moderate_uncertainty.toml"),
            "--model", "single_link", "--samples", str(samples), "--seed", str(seed), "--duration", "1.5",
            "--transient", "0.5", "--workers", "1", "--out", str(out), "--no-progress", "--batch", str(batch)]


def _env():
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def test_same_seed_same_table_and_figures(tmp_path):
    for d in ("a", "b"):
        subprocess.run(_cli(tmp_path / d, samples=4), check=True, env=_env(), capture_output=True)
    assert (tmp_path / "a/table.csv").read_bytes() == (tmp_path / "b/table.csv").read_bytes()
    assert (tmp_path / "a/summary.json").read_bytes() == (tmp_path / "b/summary.json").read_bytes()
    assert len((tmp_path / "a/table.csv").read_text().splitlines()) == 5
    for f in ("error_distribution.png", "worst_cases.png", "error_vs_parameters.png"):
        assert (tmp_path / "a/figures" / f).stat().st_size > 1000
    subprocess.run(_cli(tmp_path / "c", seed=1, samples=4), check=True, env=_env(), capture_output=True)
    assert (tmp_path / "a/table.csv").read_bytes() != (tmp_path / "c/table.csv").read_bytes()


def test_resume_after_sigkill(tmp_path):
    full, cut = tmp_path / "full", tmp_path / "cut"
    subprocess.run(_cli(full), check=True, env=_env(), capture_output=True)
    # one sample per task (one records file each): a kill loses at most the tasks in flight, so a task of 16
    # samples would be all or none
    p = subprocess.Popen(_cli(cut, batch=1), env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(list((cut / "records").glob("*.jsonl"))) < 3:
        time.sleep(0.02)
    os.killpg(p.pid, signal.SIGKILL)  # the sweep and its worker process, mid-run
    p.wait()
    n_before = len(list((cut / "records").glob("*.jsonl")))
    assert 3 <= n_before < 10, n_before  # really interrupted midway
    first = {f.name: f.read_bytes() for f in (cut / "records").glob("*.jsonl")}
    subprocess.run(_cli(cut), check=True, env=_env(), capture_output=True)
    # nothing run twice: the records written before the kill are untouched (their wall times would differ)
    assert all((cut / "records" / k).read_bytes() == v for k, v in first.items())
    assert (cut / "table.csv").read_bytes() == (full / "table.csv").read_bytes()


def test_dask_local_cluster_equals_local(two_link_path, tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = parse_spec({"parameters": {"joint1.stiffness": REL10, "gain.c1": {"dist": "choice", "values": [1, 2]},
                                      "nonideal.noise_q1": 1e-5}})
    cfg = SweepConfig(run=RunSpec.from_options(two_link_path, duration=1.0, transient=0.5), spec=spec, seed=5)
    local = run_sweep(cfg, 4, tmp_path / "local", workers=2, progress=False, figures=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        dask = run_sweep(cfg, 4, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False,
                         figures=False)
    assert dask == local
    assert (tmp_path / "dask/table.csv").read_bytes() == (tmp_path / "local/table.csv").read_bytes()


def test_table_independent_of_worker_count(tmp_path):
    """Determinism with several workers: 1 and 2 worker processes give byte-identical tables and summaries."""
    cfg = SweepConfig(run=RunSpec.from_options("single_link", duration=1.0, transient=0.5),
                      spec=load_spec(ROOT / "examples/specs/moderate_uncertainty.toml"), seed=3)
    one = run_sweep(cfg, 4, tmp_path / "one", workers=1, progress=False, figures=False)
    two = run_sweep(cfg, 4, tmp_path / "two", workers=2, progress=False, figures=False)
    assert one == two
    for f in ("table.csv", "summary.json"):
        assert (tmp_path / "one" / f).read_bytes() == (tmp_path / "two" / f).read_bytes()


def test_batched_sweep_gives_the_same_records(tmp_path, monkeypatch):
    """Samples stepped together by mujoco.batch (run_samples) give the records of one-at-a-time runs (the batch is
    bit-identical to lone compiled runs, tests/test_batch.py): drive and link parameters and a cosine disturbance
    perturbed, so every member compiles and the batch is used (counted, each member's kernel built once); and through
    run_sweep, table.csv is byte-identical with and without --batch. Sensor noise has no compiled form: such samples
    run one at a time."""
    import fjr_mujoco.compiled.batch as batch_mod  # the runner calls batch.simulate_batch, looked up when called
    from fjr_mujoco.sweep import nominal_plan, run_sample, run_samples
    spec = parse_spec({"parameters": {
        "joint1.stiffness": {"dist": "uniform_rel", "range": 0.2}, "joint1.link_mass_scale": {"dist": "uniform",
                                                                                             "low": 0.8, "high": 1.2},
        "joint1.f1_cos": {"dist": "normal", "mean": 0.0, "std": 0.1}}})
    cfg = SweepConfig(run=RunSpec(model="single_link", duration=1.0, transient=0.3, bounds="paper"), spec=spec, seed=3)
    plan = nominal_plan(cfg)
    cfg = replace(cfg, spec=resolve(cfg.spec, plan.robot, plan.gains))
    calls = []
    real = batch_mod.simulate_batch
    monkeypatch.setattr(batch_mod, "simulate_batch", lambda *a, **k: calls.append(len(a[0])) or real(*a, **k))
    import fjr_mujoco.compiled.kernel as kernel_mod  # compiled_kernel looks kernel_for up when called
    built, real_kf = [], kernel_mod.kernel_for
    monkeypatch.setattr(kernel_mod, "kernel_for", lambda c: built.append(1) or real_kf(c))
    together = run_samples(cfg, [0, 1, 2, 3])
    assert calls == [4] and len(built) == 4  # one batch; each member's kernel built once (for batchable and batch)
    alone = [run_sample(cfg, i) for i in range(4)]
    for a, b in zip(together, alone, strict=True):
        assert {k: v for k, v in a.items() if k != "wall_time_s"} == {k: v for k, v in b.items() if k != "wall_time_s"}
    run_sweep(cfg, 6, tmp_path / "one", workers=1, progress=False, figures=False, batch=1)
    run_sweep(cfg, 6, tmp_path / "batched", workers=1, progress=False, figures=False, batch=4)
    one = (tmp_path / "one" / "table.csv").read_text()
    assert one == (tmp_path / "batched" / "table.csv").read_text() and one.count("\n") == 7


def test_baseline_controller_sweeps(tmp_path):
    """A model-based baseline in a study: built from the nominal model (no bounding functions are designed for it),
    run on each perturbed plant; asking it for bounds is refused, naming why."""
    cfg = SweepConfig(run=RunSpec.from_options("two_link_paper", controller="pd_gravity", duration=0.5),
                      spec=parse_spec(MODERATE))
    s = run_sweep(cfg, 2, tmp_path, workers=1, progress=False, figures=False)
    assert s["samples"] == 2 and s["invalid"] == 0
    from fjr_mujoco.run import plan_run
    assert plan_run(RunSpec.from_options(model="two_link_paper", controller="pd_gravity", duration=0.5)).design is None
    with pytest.raises(ConfigError, match="uses the nominal model, not bounding functions"):
        plan_run(RunSpec.from_options(model="two_link_paper", controller="pd_gravity", bounds="paper"))
