"""The compiled model-based baselines (fjr_mujoco.compiled.laws.baselines) against the Python reference loop.

Both backends step the same MuJoCo model and evaluate the same laws on the same nominal model; what differs is
rounding: the compiled RNEA/CRBA order their sums differently from Pinocchio's, the compiled dynamics may fuse
multiply-adds (numba's fastmath 'contract'), its L D L^T solves differ from numpy's BLAS/LAPACK (which may fuse
multiply-adds too), and feedback linearisation's central difference divides those last-bit differences by its
step (1e-4 rad per step of the Taylor path). Measured over the runs below (this machine, an AMD EPYC with FMA):
states within 7.1e-12 (rad, rad/s; panda_flex feedback linearisation), every other signal within 3.8e-11 of
max(1, its largest value) (panda_flex command_filtered); 1.1e-11 and 4.9e-11 on an earlier machine before the
fusion and L D L^T. The
assertions: the states within STATE_TOL = 1e-10 absolute (the issue's bound) plus RTOL = 1e-11 relative (a run
that diverges carries its last-bit differences up with the signals: 3e-8 rad/s on a 1.7e5 rad/s rate,
relative 2e-13); every other signal within SIG_TOL = 1e-9 of max(1, its largest value), 20 times the worst
measured. A nominal parameter off by 1e-6 relative (the mutation tests) misses both by orders of magnitude.

Horizons: 2 s at the run builder's dt on every model but panda_flex, where the builder's dt = 2.5e-5 s makes
2 s 80000 steps, about 20 s of Python loop for each of feedback linearisation and command-filtered
backstepping (~200 us/step here): PANDA_STEPS = 4000 (0.1 s) keeps this file within its time budget. The full
2 s on panda_flex was run once (this machine, after the fusion and L D L^T): states within 4.5e-13 rad and
1.9e-11 rad/s for all five laws (feedback linearisation the largest).

Diverging runs. Past the onset of a blow-up, a loop's growth amplifies last-bit differences by its own growth
factor, so the values compared there test the CPU's rounding, not the law: on an AMD EPYC with AVX-512 the
backstepping run of tests/test_fast_nonideal.py reached z3 ~ 9.7e14 with the two loops 5.8e8 apart (6e-7
relative). For a run that diverges, :func:`assert_same` therefore compares the signals on the rows before the
blow-up's onset (:func:`blowup_onset`: the first row whose largest state exceeds 10 times the largest state of the
run's first fifth, a growth no tracking run makes) and the divergence event itself (time, signal, joint, kind of
reason), which is what a diverging run is asserted to be.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _models import IDEAL_DRIVE  # noqa: E402  (claims at the ideal drive: tests/_models.py)

from fjr_mujoco import compiled, controllers
from fjr_mujoco.compiled.dynamics import HEAD, JOINT, MASS, model_params
from fjr_mujoco.compiled.laws import baselines as fast_baselines
from fjr_mujoco.compiled.sx_numba import model_symbols
from fjr_mujoco.controllers import (
    FeedbackLinearizationController,
    PDGravityController,
)
from fjr_mujoco.reference import PointToPoint, Sinusoid
from fjr_mujoco.robot import available_models
from fjr_mujoco.run import ReferenceSpec, RunSpec, build_run, plan_run

#: every model-based baseline (a new one declared in fjr_mujoco.controllers.BASELINES is tested here unasked)
BASELINES = tuple(name for name in controllers.BASELINES if name != "dsc_nonadaptive")
STATES = ("q1", "dq1", "q2", "dq2")
STATE_TOL, RTOL, SIG_TOL = 1e-10, 1e-11, 1e-9  # module docstring
PANDA_STEPS = 4000


def _pair(spec: RunSpec):
    """(Python run, compiled run) of one spec through the run builder; the compiled one as 'auto' picks it."""
    a = build_run(plan_run(spec.with_options(backend="python"))).simulate()
    b = build_run(plan_run(spec.with_options(backend="auto"))).simulate()
    assert a.meta["backend"] == "python" and b.meta["backend"] == "compiled", b.meta["backend_notes"]
    return a, b


def blowup_onset(r) -> int:
    """Index of the first record row whose largest |state| exceeds 10 times the largest |state| over the run's
    first fifth (at least 1 rad or rad/s); the row count when there is none (module docstring)."""
    x = np.max(np.abs(np.concatenate([r[k].reshape(len(r.time), -1) for k in STATES], axis=1)), axis=1)
    if x.size == 0:
        return 0
    ref = max(1.0, float(np.max(x[: max(1, x.size // 5)])))
    above = np.nonzero(x > 10 * ref)[0]
    return int(above[0]) if above.size else x.size


def assert_same(a, b, *, sig_tol: float = SIG_TOL):
    """Same rows and time stamps, same signal names and shapes, states within STATE_TOL + RTOL, every other
    signal within sig_tol of its scale, same divergence (time, signal, joint, reason) and MuJoCo warnings. A
    diverging run's signals are compared up to the blow-up's onset (module docstring)."""
    assert list(a.signals) == list(b.signals)
    np.testing.assert_array_equal(a.time, b.time)
    rows = len(a.time) if a.divergence is None else blowup_onset(a)
    for k in a.signals:
        assert a[k].shape == b[k].shape, k
        ak, bk = a[k][:rows], b[k][:rows]
        if k in STATES:  # the bound [rad, rad/s]; relative part for diverging runs (docstring)
            np.testing.assert_allclose(bk, ak, rtol=RTOL, atol=STATE_TOL, err_msg=k)
        else:  # rounding carried through gains and solves: relative to the signal's scale (docstring)
            scale = max(1.0, float(np.max(np.abs(ak))) if ak.size else 1.0)
            np.testing.assert_allclose(bk, ak, rtol=0, atol=sig_tol * scale, err_msg=k)
    if a.divergence is None:  # a diverging run's peak is set in its blow-up
        np.testing.assert_allclose(b.meta["peak_abs_u"], a.meta["peak_abs_u"], rtol=sig_tol)
    assert a.meta["mujoco_warnings"] == b.meta["mujoco_warnings"]
    da, db = a.divergence, b.divergence
    assert (da is None) == (db is None)
    if da is not None:
        assert (da.time, da.signal, da.joint, da.reason.split(" = ")[0]) == \
            (db.time, db.signal, db.joint, db.reason.split(" = ")[0])


#: panda_flex's five compiles (n = 7, 10-40 s each cold: 107 s of the suite's 17.6 min) run in the slow step
#: (.ci/run). The default run covers the same claim in two cheaper pieces: the law glue of every baseline is one
#: generated code for any n, compared here on three_link (n = 3, a spatial arm: yaw and pitch axes); panda_flex's
#: own structure (its axes, offsets and zero pattern, the only thing its kernels add) is covered by test_sx_numba.py::
#: test_numba_source_is_casadi_bit_for_bit[panda_flex] (its generated dynamics are CasADi's bit for bit) and
#: test_fast_dynamics.py::test_matches_pinocchio[panda_flex] (that RNEA/CRBA against Pinocchio).
MODELS = [pytest.param(m, marks=pytest.mark.slow) if m == "panda_flex" else m for m in available_models()]


@pytest.mark.parametrize("controller", BASELINES)
@pytest.mark.parametrize("model", MODELS)
def test_compiled_matches_python(model, controller):
    """Every baseline on every shipped model, the run builder's defaults (gains, dt, reference, initial state,
    record thinning), 2 s (panda_flex: PANDA_STEPS steps, see the module docstring)."""
    duration = 2.0
    if model == "panda_flex":
        duration = PANDA_STEPS * plan_run(RunSpec.from_options(model=model, controller=controller, duration=1.0)).dt
    a, b = _pair(RunSpec.from_options(model=model, controller=controller, duration=duration))
    assert not a.diverged
    assert_same(a, b)


@pytest.mark.parametrize("controller", ["feedback_linearization", "command_filtered", "composite"])
def test_point_to_point_and_control_every(controller):
    """A rest-to-rest move that starts and ends inside the run (the snap path before, during and after the move,
    where its higher derivatives jump) and a control period of 3 steps (command-filtered's exact filter map and
    decays at that period)."""
    spec = RunSpec.from_options(model="two_link_paper", controller=controller, duration=2.0, control_every=3,
                                reference=ReferenceSpec(kind="point_to_point", t0=0.3, move=0.4, move_duration=1.0))
    a, b = _pair(spec)
    assert not a.diverged
    assert_same(a, b)


@pytest.mark.parametrize(("model", "controller", "gain", "signal"), [
    ("two_link_planar", "command_filtered", (("w", 1.0),), "dq2"),  # the printed law (w = 1), documented to diverge
    ("two_link_planar", "torque_pd", (("kt", 50.0),), "u"),
    ("two_link_paper", "composite", (("kd", 1.0), ("kp", 1e4)), "q2"),
])
def test_same_divergence(model, controller, gain, signal):
    """A run that diverges stops at the same step, on the same signal and joint, in both backends."""
    a, b = _pair(RunSpec.from_options(**IDEAL_DRIVE, model=model, controller=controller, duration=2.0, gain=gain))
    assert a.diverged and a.divergence.signal == signal
    assert_same(a, b)


def _mutated(real, edit):
    def builder(c):
        k = real(c)
        return dataclasses.replace(k, params=edit(k.params.copy(), c))
    return builder


def _link_mass(p, c):
    """The last link's mass in the kernel's copy of the nominal model, off by 1e-6 relative: the value of its
    symbol at the end of each generated function's input (fast_baselines' layout)."""
    n = c.n
    dp = model_params(c.nominal.dyn.model, c.nominal.dyn._perm)
    *_, vals, signature = model_symbols(dp, c.nominal.K, c.nominal.D1)
    at = HEAD + JOINT * (n - 1) + MASS
    assert signature[at] is None, "the mass is a symbol"
    k = sum(1 for x in signature[:at] if x is None) - vals.size  # from the end of each input
    fb = fast_baselines
    for x_at, y_at in ((int(p[fb.H_X0]), int(p[fb.H_Y0])), (int(p[fb.H_X1]), int(p[fb.H_Y1]))):
        if y_at > x_at:
            p[y_at + k] *= 1 + 1e-6
    return p


def _stiffness(p, c):
    k = int(p[fast_baselines.H_CONSTANTS]) + fast_baselines.CONSTANTS["pd_gravity"].span("K", c.n).start
    p[k] *= 1 + 1e-6  # K of joint 1
    return p


@pytest.mark.parametrize(("cls", "real", "edit", "controller"), [
    (FeedbackLinearizationController, fast_baselines.feedback_linearization_kernel, _link_mass,
     "feedback_linearization"),
    (PDGravityController, fast_baselines.pd_gravity_kernel, _stiffness, "pd_gravity"),
])
def test_wrong_nominal_parameter_is_caught(monkeypatch, cls, real, edit, controller):
    """The comparison can fail: a kernel whose nominal model has one parameter off by 1e-6 relative."""
    monkeypatch.setitem(compiled.kernel._REGISTRY, cls, _mutated(real, edit))
    a, b = _pair(RunSpec.from_options(model="two_link_planar", controller=controller, duration=2.0))
    with pytest.raises(AssertionError):
        assert_same(a, b)


def test_reference_to_the_snap_is_python_arithmetic():
    """ref_eval_order4 gives Reference.sample(t, 4) bit for bit (a sinusoid per joint; a quintic move before,
    inside, at the ends of and after its interval), so the fed-forward snap adds no difference of its own."""
    refs = [Sinusoid(3, amplitude=[0.5, 0.2, 1.1], omega=[0.5, 3.0, 7.3], phase=[0.0, 0.7, 2.0],
                     offset=[0.1, -0.3, 0.0]),
            PointToPoint([0.1, -0.2], [0.6, 0.4], t0=0.3, duration=1.7)]
    times = [0.0, 0.3, 0.3 + 1e-12, 0.77, 1.234567, 2.0, 2.0 + 1e-12, 2.5, 11.3]
    for ref in refs:
        rp = compiled.reference.ref_params(ref)
        out = np.zeros((5, ref.n))
        for t in times:
            compiled.reference.ref_eval_order4(rp, t, out)
            np.testing.assert_array_equal(out, np.stack(ref.sample(t, 4)), err_msg=f"{type(ref).__name__} t={t}")


def test_point_to_point_of_higher_degree_is_refused():
    """Degree 7 and 9 moves have no compiled form (the compiled reference is the quintic): refused, not
    silently replaced."""
    plan = plan_run(RunSpec.from_options(model="two_link_planar", controller="feedback_linearization", duration=1.0))
    run = build_run(plan)
    ref = PointToPoint([0.0, 0.0], [0.3, 0.3], degree=9)
    assert "degree 9" in compiled.unsupported(run.robot, run.controller, ref, None)


def test_batch_of_perturbed_plants_matches_lone_runs():
    """simulate_batch runs the baselines' kernels per member (own buffers, own nominal-model scratch): the same
    records as lone compiled runs, on two plants with different stiffness."""
    from fjr_mujoco.compiled.batch import simulate_batch
    from fjr_mujoco.perturb import apply_changes
    from fjr_mujoco.simulate import simulate
    plan = plan_run(RunSpec.from_options(model="two_link_paper", controller="command_filtered", duration=0.5))
    k1 = float(plan.robot.stiffness[0])
    plants = [apply_changes(plan.robot, {"joint1.stiffness": f * k1}) for f in (0.9, 1.1)]
    plants = [p.with_timestep(plan.dt) for p in plants]
    ctrls = [build_run(plan).controller for _ in plants]
    rs = simulate_batch(plants, ctrls, plan.reference, duration=0.5, initial=plan.initial, nthread=2)
    for p, r in zip(plants, rs, strict=True):
        lone = simulate(p, build_run(plan).controller, plan.reference, duration=0.5, initial=plan.initial,
                        backend="compiled")
        for k in lone.signals:
            np.testing.assert_array_equal(r[k], lone[k], err_msg=k)
    assert not np.array_equal(rs[0]["q1"], rs[1]["q1"])


def test_fjr_run_says_the_compiled_loop_is_used(tmp_path, capsys):
    """`fjr run --controller pd_gravity` (backend auto) runs and names the compiled loop."""
    from fjr_mujoco.cli import main
    assert main(["run", "two_link_planar", "--controller", "pd_gravity", "--duration", "0.05", "--out",
                 str(tmp_path)]) == 0
    assert "controller pd_gravity (compiled loop)" in capsys.readouterr().out


def _synthetic(q, diverged: bool):
    from fjr_mujoco.result import Result
    t = np.arange(len(q)) * 1e-3
    sig = {k: np.asarray(q, float).reshape(-1, 1).copy() for k in STATES} | {"u": np.zeros((len(q), 1))}
    dv = {"time": float(t[-1]), "signal": "q1", "joint": "j", "value": float(q[-1]), "reason": "|q1| = x > 1"} \
        if diverged else None
    return Result.from_run(t, sig, dt=1e-3, joint_names=("j",), divergence=dv, meta={"peak_abs_u": [0.0],
                                                                                        "mujoco_warnings": {}})


def test_diverging_runs_compared_up_to_the_blowup_only():
    """The comparison of two diverging runs ignores rows past the onset (values 1e6 apart at 1e14) but still sees
    a difference before it (1e-6 rad at row 3): the check is portable and can fail."""
    q = [0.1, 0.2, 0.1, 0.2, 0.1, 50.0, 1e6, 1e14]
    a = _synthetic(q, True)
    assert blowup_onset(a) == 5  # 50 > 10 x max(1, max |q| over the first fifth)
    assert_same(a, _synthetic(q[:-1] + [1e14 + 1e6], True))
    with pytest.raises(AssertionError):
        assert_same(a, _synthetic(q[:3] + [0.2 + 1e-6] + q[4:], True))
    with pytest.raises(AssertionError):  # a tracking run is compared on every row
        assert_same(_synthetic(q, False), _synthetic(q[:-1] + [1e14 + 1e6], False))
