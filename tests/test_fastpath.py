"""The compiled closed loop (fjr_mujoco.compiled) against the Python reference loop.

What "the same" means here: both backends run the same MuJoCo steps (mj_step1/mj_step2 vs mj_step with the
control callback, which MuJoCo documents as the same computation) and the same law; the compiled law writes
the arithmetic in the same order, so on single_link the records agree to the last bit (measured: max
difference 0.0 on every signal). Dot products over several joints are summed in index order in the compiled
law but by BLAS in numpy, so on the arms the last bits differ; where the printed gains blow up (panda_flex, rates
of 1e3..1e4 rad/s within 130 steps) those differences grow with the signals (measured relative 3e-13). The
assertions allow 1e-10 absolute (the issue's bound, in rad for the angles) plus 1e-11 relative, while a wrong
sign, gain or state update (relative differences >= 1e-7; shown by the mutated-law test) fails them.

Durations: 2 s on single_link at its own dt = 1 ms; on the arms 2000-3000 steps at their own time steps (the
tuning rule's dt would need 10^5..10^6 steps for 2 s, minutes of Python loop per model).
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest
from _models import IDEAL_DRIVE, unrated  # noqa: E402  (claims at the ideal drive: tests/_models.py)

from fjr_mujoco import compiled
from fjr_mujoco.bounds import BoundingFunctions, PolynomialBounds
from fjr_mujoco.controllers import DSCController, DSCGains
from fjr_mujoco.controllers.dsc import DSCOptions
from fjr_mujoco.controllers.nonideal import NonIdeal, NonIdealController
from fjr_mujoco.design import design_bounds
from fjr_mujoco.errors import ConfigError
from fjr_mujoco.paper import paper_bounds, paper_case
from fjr_mujoco.perturb import make_disturbance
from fjr_mujoco.reference import PointToPoint, Sinusoid
from fjr_mujoco.robot import USERDATA_WORDS, available_models, load_robot
from fjr_mujoco.simulate import Disturbance, DivergenceLimits, estimate_step_cost, resolve_record_every, simulate

TOL = 1e-10  # absolute [rad] and the same number for every other signal: see the module docstring
RTOL = 1e-11


def assert_same(a, b, tol=TOL, rtol=RTOL):
    """Two Results: same rows, same time stamps, every signal within tol, same divergence and flags."""
    assert a.signals.keys() == b.signals.keys()
    assert a.meta.keys() == b.meta.keys()
    np.testing.assert_array_equal(a.time, b.time)
    for k in a.signals:
        assert a[k].shape == b[k].shape, k
        np.testing.assert_allclose(a[k], b[k], rtol=rtol, atol=tol, err_msg=k)
    np.testing.assert_allclose(a.meta["peak_abs_u"], b.meta["peak_abs_u"], rtol=rtol, atol=tol)
    for k in ("mujoco_warnings", "record_every", "controller"):
        assert a.meta[k] == b.meta[k], k
    assert a.interrupted == b.interrupted
    da, db = a.divergence, b.divergence
    assert (da is None) == (db is None)
    if da is not None:
        assert {k: da[k] for k in ("time", "signal", "reason")} == {k: db[k] for k in ("time", "signal", "reason")}
        assert da.get("joint") == db.get("joint")


def both(robot, make, ref, **kw):
    return simulate(robot, make(), ref, backend="python", **kw), simulate(robot, make(), ref, backend="compiled", **kw)


@pytest.fixture(scope="module")
def single():
    return paper_case("a")


# ---- layout ------------------------------------------------------------------------------------------------
def test_layout_found_and_verified_on_a_real_mjdata(single):
    layout = compiled.data_layout()
    d = mujoco.MjData(compiled.with_userdata(single.robot.model))
    compiled.verify_layout(layout, d)  # raises on a mismatch


@pytest.mark.parametrize("field", ["time", "badqacc_number", "warning", "ctrl", "qfrc_applied", "userdata",
                                   "sensordata"])
def test_wrong_offset_is_refused(single, field):
    """Each field shifted by one word (what a changed mjData struct would look like) is refused."""
    layout = compiled.data_layout()
    d = mujoco.MjData(compiled.with_userdata(single.robot.model))
    bad = dataclasses.replace(layout, **{field: getattr(layout, field) + 8})
    with pytest.raises(compiled.LayoutError, match=field):
        compiled.verify_layout(bad, d)


def test_wrong_layout_refused_before_the_first_step(single, monkeypatch):
    layout = compiled.data_layout()
    monkeypatch.setattr(compiled.layout, "_LAYOUT", dataclasses.replace(layout, sensordata=layout.sensordata + 8))
    before = mujoco.get_mjcb_control()
    with pytest.raises(compiled.LayoutError, match="sensordata"):
        simulate(single.robot, DSCController(1, paper_bounds("a")), Sinusoid(1), duration=0.1, backend="compiled")
    assert mujoco.get_mjcb_control() is before


def _plain_model():
    """The shipped single-link model as MuJoCo's own loader compiles it (nuserdata = 0, as in the file)."""
    return mujoco.MjModel.from_xml_path(str(load_robot("single_link").path))


def test_loaded_models_have_room_in_userdata(single):
    assert single.robot.model.nuserdata >= USERDATA_WORDS
    assert compiled.with_userdata(single.robot.model) is single.robot.model


def test_model_without_userdata_room_is_refused():
    d = mujoco.MjData(_plain_model())
    with pytest.raises(compiled.LayoutError, match="nuserdata"):
        compiled.verify_layout(compiled.data_layout(), d)


def test_userdata_copy_is_the_same_model(single):
    """The copy with room in userdata steps bit for bit like the original (open loop, a torque ramp), and like the
    model load_robot compiles from the spec."""
    m = _plain_model()
    c = compiled.with_userdata(m)
    assert c.nuserdata == USERDATA_WORDS and m.nuserdata == 0
    out = []
    for model in (m, c, single.robot.model):
        d = mujoco.MjData(model)
        d.qpos[:] = 0.3
        for k in range(500):
            d.ctrl[:] = 0.01 * k
            mujoco.mj_step(model, d)
        out.append(d.qpos.copy())
    np.testing.assert_array_equal(out[0], out[1])
    np.testing.assert_array_equal(out[0], out[2])


# ---- DSC against the reference loop ------------------------------------------------------------------------
def test_dsc_single_link_2s_matches_python(single):
    a, b = both(single.robot, lambda: DSCController(1, paper_bounds("a")), Sinusoid(1), duration=2.0)
    assert not a.diverged and a.time.size == 2000  # dt 1 ms, control rate 1 kHz: every step recorded
    assert_same(a, b)
    assert b.meta["backend"] == "compiled" and a.meta["backend"] == "python"


@pytest.mark.parametrize("options", [DSCOptions(filter_init="printed"), DSCOptions(theta_bounds=(0.05, 0.100005))])
def test_dsc_options_match_python(single, options):
    a, b = both(single.robot, lambda: DSCController(1, paper_bounds("a"), options=options), Sinusoid(1),
                duration=2.0)
    assert_same(a, b)
    if options.theta_bounds:  # the projection is active on this run (theta-hat reaches 0.1000072 unprojected)
        assert np.max(b["theta_hat"]) == 0.100005


def test_dsc_x4bar_feedforward_matches_python(single):
    """The named reading "x4bar' in u" (DSCOptions.x4bar_feedforward = b2 = J = 1 kg m^2, the single link's rotor
    inertia) in both loops: bit for bit, and a different run from the printed law's (the term is active: u moves
    by b2 rho2 / tau4, with tau4 = 0.03 s)."""
    opts = DSCOptions(x4bar_feedforward=1.0)
    a, b = both(single.robot, lambda: DSCController(1, paper_bounds("a"), options=opts), Sinusoid(1), duration=2.0)
    assert_same(a, b)
    printed = simulate(single.robot, DSCController(1, paper_bounds("a")), Sinusoid(1), duration=2.0,
                       initial="reference", backend="compiled")
    assert np.max(np.abs(b["u"] - printed["u"])) > 1e-3


def test_paper_case_b_disturbance_matches_python():
    """Case b: perturbed plant and f1 = -0.5 cos q1, f2 = -0.5 cos q2 evaluated in the callback."""
    pc = paper_case("b")
    a, b = both(pc.robot, lambda: DSCController(1, paper_bounds("b", "assumption3")), Sinusoid(1), duration=2.0,
                disturbance=pc.disturbance)
    assert_same(a, b)
    off, _ = both(pc.robot, lambda: DSCController(1, paper_bounds("b", "assumption3")), Sinusoid(1), duration=2.0)
    k = min(off.time.size, b.time.size)  # without the disturbance this loop diverges at 18 ms
    assert np.max(np.abs(off["dq1"][:k] - b["dq1"][:k])) > 1e-3  # the disturbance acts (measured 0.02 rad/s)


def test_sweep_disturbance_family_matches_python(single):
    """Every term of perturb.make_disturbance (cos, bias, sinusoid) on both f1 and f2."""
    dist = make_disturbance(single.robot, {"joint1.f1_cos": 0.3, "joint1.f1_bias": -0.2, "joint1.f1_sin_amp": 0.4,
                                           "joint1.f1_sin_omega": 3.0, "joint1.f1_sin_phase": 0.5,
                                           "joint1.f2_bias": 0.25})
    a, b = both(single.robot, lambda: DSCController(1, paper_bounds("a", "assumption3")), Sinusoid(1),
                duration=2.0, disturbance=dist)
    assert_same(a, b)


def test_dsc_control_every_and_point_to_point(single):
    ref = PointToPoint([0.0], [0.8], t0=0.2, duration=1.0)
    a, b = both(single.robot, lambda: DSCController(1, paper_bounds("a")), ref, duration=2.0, control_every=3,
                initial="rest", record_every=7)
    assert a.meta["record_every"] == 7
    assert_same(a, b)


ARMS = [name for name in available_models() if name != "single_link"]


@pytest.mark.parametrize("name", ARMS)
def test_dsc_arms_match_python(name):
    """Every shipped arm, its own dt, designed bounds (a few hundred samples: only a bounds object is needed),
    3000 steps (or to the divergence: the printed gains diverge on most arms, which is compared too)."""
    robot = unrated(load_robot(name))
    design = design_bounds(robot, n_samples=200)
    n = robot.n
    ref = Sinusoid(n, amplitude=0.3, omega=1.0, phase=np.arange(n) * np.pi / 4)
    dt = float(robot.model.opt.timestep)
    a, b = both(robot, lambda: DSCController(n, design.bounding_functions(), DSCGains()), ref,
                duration=3000 * dt, record_rate=np.inf)
    assert_same(a, b)


@pytest.mark.parametrize("name", ARMS)
@pytest.mark.parametrize("controller", ["dsc", "dsc_nonadaptive"])
def test_arm_default_law_matches_python(name, controller):
    """The arms' default DSC law (the derived feedforward_scaled variant with per-joint weight, its rule's gains
    and step: fjr_mujoco.run) and the frozen-theta-hat baseline, compiled against Python, 2000 steps each: the
    same elementwise arithmetic in the same order, so the same tolerance as the printed law."""
    from fjr_mujoco.run import RunSpec, build_run, plan_run
    plan = plan_run(RunSpec.from_options(**IDEAL_DRIVE, model=name, controller=controller, duration=1.0))
    assert plan.dsc_options.law == "feedforward_scaled"
    run = build_run(plan)
    a, b = both(run.robot, lambda: build_run(plan).controller, run.reference, duration=2000 * plan.dt,
                record_rate=np.inf)
    # the angles and rates within TOL (the 1e-10 rad). A last-bit difference (one ulp, 2e-16 rad, measured
    # on two_link_paper) passes through the rotor stage's gain k_u = 400 N m s/rad: the torque and the signals
    # behind it agree to 1e-8 relative (measured 3.8e-9 N m on 6 N m), not to 1e-10 absolute
    for k in ("q1", "dq1", "q2", "dq2", "qd"):
        np.testing.assert_allclose(a[k], b[k], rtol=RTOL, atol=TOL, err_msg=k)
    for k in a.signals:
        np.testing.assert_allclose(a[k], b[k], rtol=1e-8, atol=1e-8, err_msg=k)
    assert a.divergence == b.divergence and a.meta["mujoco_warnings"] == b.meta["mujoco_warnings"]
    if controller == "dsc_nonadaptive":
        assert np.all(b["theta_hat"] == plan.gains.theta_hat0)


def test_mutated_law_is_caught(single, monkeypatch):
    """The comparison can fail: the compiled law with c2 off by 1e-6 differs from the reference by far more
    than TOL."""
    real = compiled.laws.dsc.dsc_kernel

    def mutated(c):
        k = real(c)
        p = k.params.copy()
        p[compiled.laws.dsc.P_C2] += 1e-6
        return dataclasses.replace(k, params=p)

    monkeypatch.setitem(compiled.kernel._REGISTRY, DSCController, mutated)
    a, b = both(single.robot, lambda: DSCController(1, paper_bounds("a")), Sinusoid(1), duration=2.0)
    with pytest.raises(AssertionError):
        assert_same(a, b)


# ---- divergence, warnings, interrupt ------------------------------------------------------------------------
def test_same_divergence_by_limit(single):
    """A run stopped by the angle limit (the reference reaches 0.45 rad at t = 2.2 s; the rotor leads the link):
    same time, signal, joint, reason and rows."""
    lim = DivergenceLimits(angle=0.45)
    a, b = both(single.robot, lambda: DSCController(1, paper_bounds("a")), Sinusoid(1), duration=4.0, limits=lim)
    assert a.diverged and a.divergence.signal in ("q1", "q2") and 1.0 < a.time[-1] < 2.5
    assert_same(a, b)


def test_warning_counts_at_a_divergence_are_the_python_loops(single, monkeypatch):
    """At a divergence the callback itself copies MuJoCo's warning counters of the stopping step (nothing is
    replayed): a counter raised before the stop (set by hand in the initial data: mjWARN_CONTACTFULL = 3) is
    reported by both loops, under its own name. A layout whose warning offset is off is refused
    (test_wrong_offset_is_refused['warning'])."""
    import fjr_mujoco.compiled.loop as compiled_loop
    import fjr_mujoco.simulate as sim
    real = sim.initial_data

    def marked(*args, **kw):
        d = real(*args, **kw)
        d.warning[int(mujoco.mjtWarning.mjWARN_CONTACTFULL)].number = 3
        return d

    monkeypatch.setattr(sim, "initial_data", marked)  # the Python loop's
    monkeypatch.setattr(compiled_loop, "initial_data", marked)  # the compiled loop's
    lim = DivergenceLimits(angle=0.45)
    a, b = both(single.robot, lambda: DSCController(1, paper_bounds("a")), Sinusoid(1), duration=4.0, limits=lim)
    assert a.diverged and a.meta["mujoco_warnings"] == {"mjWARN_CONTACTFULL": 3}
    assert_same(a, b)


def test_same_divergence_at_a_large_step(single):
    """The printed law at dt = 20 ms diverges (explicit filter/plant loop unstable): same record in both."""
    rb = single.robot.with_timestep(0.02)
    a, b = both(rb, lambda: DSCController(1, paper_bounds("a")), Sinusoid(1), duration=5.0)
    assert a.diverged
    assert_same(a, b)


def test_same_bad_acceleration_behaviour(single):
    """A spring far too stiff for dt = 1 ms (K = 1e7 N m/rad: dt omega ~ 4) with the divergence limits off ends
    in MuJoCo's bad-acceleration warning (after which MuJoCo resets the data): both report 'qacc' at the same
    time (7 ms), keep the same rows and the same warning counts."""
    rb = single.robot.with_timestep(1e-3)
    rb.model.tendon_stiffness[rb.tendon_id] = 1e7
    inf = DivergenceLimits(angle=np.inf, rate=np.inf, torque=np.inf)
    a, b = both(rb, lambda: DSCController(1, paper_bounds("a")), Sinusoid(1), duration=1.0, limits=inf)
    assert a.divergence.signal == "qacc" and a.divergence.time < 0.1
    assert "mjWARN_BADQACC" in a.meta["mujoco_warnings"]
    assert_same(a, b)


def test_interrupt_keeps_the_partial_result(single):
    """A KeyboardInterrupt from the progress callback (as Ctrl-C between chunks) keeps what was recorded."""
    calls = []

    def stop(t):
        calls.append(t)
        raise KeyboardInterrupt

    before = mujoco.get_mjcb_control()
    r = simulate(single.robot, DSCController(1, paper_bounds("a")), Sinusoid(1), duration=60.0,
                 backend="compiled", progress=stop)
    assert r.interrupted and not r.diverged
    assert r.time.size == compiled.FIRST_CHUNK  # the first chunk of steps, every step recorded (dt 1 ms, 1 kHz)
    assert calls == [pytest.approx(compiled.FIRST_CHUNK * 1e-3)]
    assert mujoco.get_mjcb_control() is before
    full = simulate(single.robot, DSCController(1, paper_bounds("a")), Sinusoid(1),
                    duration=compiled.FIRST_CHUNK * 1e-3,
                    backend="python")
    np.testing.assert_allclose(r["q1"], full["q1"], rtol=0, atol=TOL)


def test_python_path_unaffected_by_an_installed_callback(single):
    make = lambda: DSCController(1, paper_bounds("a"))  # noqa: E731
    plain = simulate(single.robot, make(), Sinusoid(1), duration=0.5)
    cb = compiled.compiled_callback(compiled.kernel_for(make()))
    with compiled.installed(cb):
        inside = simulate(single.robot, make(), Sinusoid(1), duration=0.5)
    for k in plain.signals:
        np.testing.assert_array_equal(plain[k], inside[k])


# ---- refusals ------------------------------------------------------------------------------------------------
def test_refusals_name_the_reason(single):
    c = DSCController(1, paper_bounds("a"))
    pb = single.robot
    with pytest.raises(ConfigError, match="disturbance f1 .* is a Python function"):
        simulate(pb, c, Sinusoid(1), duration=0.01, backend="compiled",
                 disturbance=Disturbance(f1=lambda t, q, v: 0.1 * q, description="0.1 q1"))
    odd = BoundingFunctions(lambda q, v: 1.0, PolynomialBounds(), PolynomialBounds())
    with pytest.raises(ConfigError, match="phi0 is a function"):
        simulate(pb, DSCController(1, odd), Sinusoid(1), duration=0.01, backend="compiled")
    wrapped = NonIdealController(DSCController(1, odd), NonIdeal(quant_q1=1e-3))  # compiles where its inner law does
    with pytest.raises(ConfigError, match="non-ideal wrapper around 'dsc': .*phi0 is a function"):
        simulate(pb, wrapped, Sinusoid(1), duration=0.01, backend="compiled")
    r = simulate(pb, wrapped, Sinusoid(1), duration=0.01, backend="auto")
    assert r.meta["backend"] == "python" and "non-ideal wrapper around 'dsc'" in r.meta["backend_notes"][0]
    with pytest.raises(ConfigError, match="backend must be one of"):
        simulate(pb, c, Sinusoid(1), duration=0.01, backend="gpu")


@dataclasses.dataclass(frozen=True)
class FutureOptions(DSCOptions):
    """Stand-in for a DSCOptions that has grown a field the compiled law does not know."""

    law_variant: str = "printed"


def test_unknown_dsc_options_are_refused():
    with pytest.raises(ConfigError, match="FutureOptions"):
        compiled.laws.dsc.dsc_kernel(DSCController(1, paper_bounds("a"), options=FutureOptions()))
    with pytest.raises(ConfigError, match="law_variant='other'"):
        compiled.kernel.check_options(FutureOptions(law_variant="other"), compiled.laws.dsc.KNOWN_OPTIONS, "dsc")
    # at its default: the printed law
    compiled.kernel.check_options(FutureOptions(), compiled.laws.dsc.KNOWN_OPTIONS, "dsc")


# ---- records at an output rate ---------------------------------------------------------------------------------
def test_record_every_rules():
    assert resolve_record_every(1e-3, 1, None, None) == 1  # 1 kHz control rate: every step
    assert resolve_record_every(1e-6, 1, None, None) == 1000  # capped at 1 kHz
    assert resolve_record_every(1e-4, 50, None, None) == 50  # control rate 200 Hz < 1 kHz
    assert resolve_record_every(1e-6, 1, None, 100.0) == 10_000
    assert resolve_record_every(1e-6, 1, None, np.inf) == 1
    assert resolve_record_every(1e-6, 1, 3, None) == 3
    with pytest.raises(ConfigError, match="not both"):
        resolve_record_every(1e-3, 1, 2, 100.0)
    with pytest.raises(ConfigError, match="record_rate must be > 0"):
        resolve_record_every(1e-3, 1, None, -1.0)


def test_record_size_does_not_depend_on_dt(single, tmp_path):
    """At a fixed record rate the record (rows, bytes in memory, arrays in the file) is the same at dt = 1e-3 and
    dt = 1e-5 s; only the values differ."""
    sizes = []
    for dt in (1e-3, 1e-5):
        r = simulate(single.robot.with_timestep(dt), DSCController(1, paper_bounds("a")), Sinusoid(1),
                     duration=1.0, record_rate=100.0, backend="compiled")
        assert not r.diverged
        r.save(tmp_path / f"{dt}.npz")
        sizes.append((r.time.size, sum(v.nbytes for v in r.signals.values()),
                      {k: v.shape for k, v in r.signals.items()}))
    assert sizes[0] == sizes[1] and sizes[0][0] == 100


# ---- backstepping ----------------------------------------------------------------------------------------------
def _bs(case_or_robot, law="corrected", options=None, ref=None, backend="auto"):
    from fjr_mujoco.controllers.backstepping import (
        BacksteppingBounds,
        BacksteppingController,
        BacksteppingGains,
        BacksteppingOptions,
        paper_case_constants,
    )
    options = options or BacksteppingOptions()
    if isinstance(case_or_robot, str):
        consts = paper_case_constants(case_or_robot)
        if law == "knownB":
            consts = dataclasses.replace(consts, b1=consts.b2)
        return lambda: BacksteppingController(1, paper_bounds(case_or_robot), consts,
                                              BacksteppingGains.tracking_single_link(), reference=ref, law=law,
                                              options=options)
    robot = case_or_robot
    bf = design_bounds(robot, n_samples=200).bounding_functions()
    consts = BacksteppingBounds(b2=float(max(robot.rotor_inertia)))
    return lambda: BacksteppingController(robot.n, bf, consts, BacksteppingGains.tracking_single_link(),
                                          reference=ref, law=law, options=options, backend=backend)


@pytest.mark.parametrize("law", ["corrected", "printed", "knownB"])
def test_backstepping_single_link_matches_python(single, law):
    ref = Sinusoid(1)
    a, b = both(single.robot, _bs("a", law, ref=ref), ref, duration=2.0)
    assert_same(a, b)


def test_backstepping_options_match_python(single):
    from fjr_mujoco.controllers.backstepping import BacksteppingOptions
    ref = Sinusoid(1)
    a, b = both(single.robot, _bs("a", options=BacksteppingOptions(cancel_a2=True, theta_bounds=(0.05, 0.1001)),
                                  ref=ref), ref, duration=2.0)
    assert_same(a, b)


@pytest.mark.parametrize("name", ["two_link_planar", "three_link"])
def test_backstepping_arms_match_python(name):
    """n = 2 and 3: 2000 steps at the model's dt or to the divergence (the law diverges within milliseconds on these
    arms, a documented finding; compared too). The Python law evaluates CasADi's graph, which the compiled law
    writes out as numba code: one source, so the two agree to the suite's bounds (the sympy code, which the Python
    law ran for n <= 3 before, carried a rounding difference up with the blow-up: 1e-11 relative on a 1.4e9 N m
    torque; it is now only the pieces' oracle, tests/test_backstepping_n.py)."""
    robot = unrated(load_robot(name))
    n = robot.n
    ref = Sinusoid(n, amplitude=0.3, phase=np.arange(n) * np.pi / 4)
    duration = 2000 * float(robot.model.opt.timestep)
    a, b = both(robot, _bs(robot, ref=ref), ref, duration=duration, record_rate=np.inf)
    assert_same(a, b)


def test_backstepping_refusals(single):
    ref = Sinusoid(1)
    with pytest.raises(ConfigError, match="own reference differs"):
        simulate(single.robot, _bs("a", ref=Sinusoid(1, amplitude=0.2))(), ref, duration=0.01, backend="compiled")
    # n > 3 compiles from CasADi's graph (fjr_mujoco.compiled.laws.backstepping): tests/test_bs_numba.py


def test_estimate_step_cost_is_a_measured_speed(single):
    """Measured, so only its sense is asserted: positive and far below the Python loop's 1 ms per step budget on
    single_link; NaN when the loop diverges within the measurement (the printed law at dt = 20 ms)."""
    c = DSCController(1, paper_bounds("a"))
    cost = estimate_step_cost(single.robot, c, Sinusoid(1), steps=2000, backend="compiled")
    assert 0 < cost < 1e-3
    assert np.isnan(estimate_step_cost(single.robot.with_timestep(0.02), c, Sinusoid(1), steps=2000))


def test_chunks_double_from_the_first_to_the_largest():
    """The compiled loop's chunks (steps between looks from Python): FIRST_CHUNK, then doubling up to CHUNK, the last
    one cut at the run's end, adding up to the run. So a run that stops at step k has stepped at most
    max(FIRST_CHUNK, k) steps past it (the plant goes on stepping to the chunk's end), and a run of CHUNK steps or
    more makes log2(CHUNK / FIRST_CHUNK) + 1 extra looks."""
    steps = 3 * compiled.CHUNK + 7
    sizes, done = [], 0
    while done < steps:
        sizes.append(compiled.kernel.chunk_steps(done, steps))
        done += sizes[-1]
    assert done == steps and sizes[0] == compiled.FIRST_CHUNK and max(sizes) == compiled.CHUNK
    starts = np.cumsum([0] + sizes[:-1])
    assert all(n <= max(compiled.FIRST_CHUNK, k0) for k0, n in zip(starts, sizes, strict=True))
    assert sizes[-1] == steps - starts[-1] and all(0 < n <= compiled.CHUNK for n in sizes)
    assert compiled.kernel.chunk_steps(0, 10) == 10  # a short run: one chunk
