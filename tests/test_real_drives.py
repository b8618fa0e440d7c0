"""Real drives and real control rates (issue 22): rated torque enforced by MuJoCo, commanded and applied torque
recorded in both loops, the control period a whole number of physics steps with the law held in between, the gain
rules designed for the control period, flexify copying URDF effort limits, and the drive non-idealities as
perturbation keys that change MuJoCo's own model fields.

Runs are short (tens of milliseconds of simulated time); the compiled runs share the DSC kernel that
tests/test_compiled_digests.py compiles anyway.
"""

from __future__ import annotations

import copy
import importlib.metadata
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from fjr_mujoco.cli import main
from fjr_mujoco.errors import ConfigError
from fjr_mujoco.perturb import apply_changes
from fjr_mujoco.result import metrics
from fjr_mujoco.robot import available_models, load_robot
from fjr_mujoco.run import RunSpec, build_run, plan_run

MODELS = available_models()


def _run(model: str, backend: str, **kw):
    kw.setdefault("duration", 0.01 if model == "panda_flex" else 0.03)  # panda_flex: 1000 steps of 1e-5 s
    plan = plan_run(RunSpec.from_options(model=model, controller="dsc", backend=backend, record_rate=math.inf, **kw))
    return plan, build_run(plan).simulate()


@pytest.mark.parametrize("backend", ["python", "compiled"])
@pytest.mark.parametrize("model", MODELS)
def test_applied_torque_never_exceeds_the_rating(model, backend):
    """Saturation is MuJoCo's: on every shipped model, in either loop, the applied torque (``actuator_force``)
    never exceeds the model's rating, nor a limit set at half the unlimited run's peak command (so that the law
    surely commands more than it: the check would fail if the limit were not applied, as the unlimited run shows
    by applying that peak)."""
    _, free = _run(model, backend, torque_limit="none")
    peak = np.asarray(free.meta["peak_abs_u"])
    assert np.array_equal(np.asarray(free.meta["peak_abs_u_applied"]), peak)  # unlimited: applied = commanded
    half = tuple(0.5 * peak)
    plan, r = _run(model, backend, torque_limit=half)
    done = np.isfinite(r["u_applied"]).all(axis=1)  # the row a run stops at applies nothing (NaN)
    assert np.all(np.abs(r["u_applied"][done]) <= np.asarray(half))
    assert np.any(np.abs(r["u"][done]) > np.asarray(half))
    assert np.all(np.asarray(r.meta["peak_abs_u_applied"]) <= np.asarray(half))
    met = metrics(r, t_transient=0.0)
    assert met["saturation_fraction"] > 0 and met["peak_torque_applied"] <= max(half)
    plan, rated = _run(model, backend)
    rating = plan.robot.torque_limit
    assert np.all(np.isfinite(rating)) == (model != "single_link")  # the paper gives the single link no rating
    ok = np.isfinite(rated["u_applied"]).all(axis=1)
    assert np.all(np.abs(rated["u_applied"][ok]) <= rating)


@pytest.mark.parametrize("backend", ["python", "compiled"])
def test_commanded_equals_applied_when_unsaturated(backend):
    """Without a limit the applied torque is the commanded one, bit for bit, and no period counts as saturated;
    with a limit above the run's peak likewise (the clamp is inactive, not approximate)."""
    for limit in ("none", (1e6, 1e6)):
        _, r = _run("two_link_paper", backend, torque_limit=limit)
        assert not r.diverged
        assert np.array_equal(r["u"], r["u_applied"])
        assert r.meta["saturated_periods"] == [0, 0] and metrics(r)["saturation_fraction"] == 0.0
    _, r = _run("two_link_paper", backend)  # rated: the start-up burst saturates, so they differ
    assert not np.array_equal(r["u"], r["u_applied"])


def test_compiled_applied_torque_is_the_python_loops_bit_for_bit():
    """The compiled callback computes MuJoCo's clamp itself (ctrlrange, then forcerange, as mju_clip); the Python
    loop reads ``actuator_force`` after ``mj_step2``. Every signal (u_applied included) and every counter agree
    exactly on a saturating two-link run at its rated limits and 1 kHz."""
    _, py = _run("two_link_planar", "python")
    _, cp = _run("two_link_planar", "compiled")
    assert cp.meta["backend"] == "compiled" and py.meta["backend"] == "python"
    assert py.meta["saturated_periods_any"] > 0
    assert py.signals.keys() == cp.signals.keys()
    for k in py.signals:
        assert np.array_equal(py[k], cp[k], equal_nan=True), k
    for key in ("peak_abs_u", "peak_abs_u_applied", "saturated_periods", "saturated_periods_any", "control_periods"):
        assert py.meta[key] == cp.meta[key], key


def test_control_period_is_whole_steps_and_the_law_is_held():
    """The arms default to 1 kHz (panda_flex: its published rate, stored in the model) with the physics step
    chosen for the spring modes and dividing the period; the law is evaluated once per period and held (u is the
    same on every step of a period and moves between periods). A step that does not divide the period is refused."""
    panda = plan_run(RunSpec.from_options(model="panda_flex", controller="pd_gravity", duration=0.01))
    assert load_robot("panda_flex").control_rate == 1000.0
    assert panda.control_period == pytest.approx(1e-3, rel=1e-12) and panda.control_every * panda.dt == \
        pytest.approx(1e-3, rel=1e-12) and panda.control_every == 100
    plan, r = _run("two_link_planar", "python", duration=0.02, torque_limit="none")
    k = plan.control_every
    assert k == 2 and plan.dt * plan.robot.fastest_mode() <= 0.02
    u = r["u"][: (len(r.time) // k) * k].reshape(-1, k, 2)
    assert np.all(u == u[:, :1, :])  # held within each period
    assert np.any(u[1:, 0] != u[:-1, 0])  # and updated between periods
    _, every = _run("two_link_planar", "python", duration=0.02, torque_limit="none", control_rate=math.inf)
    assert np.any(every["u"][1::2] != every["u"][0::2][: len(every["u"][1::2])])  # control every step differs
    with pytest.raises(ConfigError, match="not a whole number of physics steps"):
        plan_run(RunSpec.from_options(model="two_link_planar", duration=0.02, dt=3e-4, control_rate=1000.0))
    single = plan_run(RunSpec.from_options(model="single_link", duration=0.02))
    assert single.control_every == 1 and single.dt == 1e-3  # the paper's setting


def test_gain_rules_design_for_the_control_period():
    """The arms' DSC and backstepping rules get the control period, not the physics step: at the same physics
    step, a slower control rate gives the rule's gains for that slower period (and so other gains)."""
    from fjr_mujoco.tuning import suggest_backstepping, suggest_law
    p1 = plan_run(RunSpec.from_options(model="two_link_planar", duration=0.5, dt=2.5e-4, control_rate=1000.0))
    p2 = plan_run(RunSpec.from_options(model="two_link_planar", duration=0.5, dt=2.5e-4, control_rate=500.0))
    assert p1.dt == p2.dt and (p1.control_every, p2.control_every) == (4, 8)
    assert p1.gains == suggest_law(p1.robot, p1.design, law=p1.dsc_options.law, dt=1e-3).gains
    assert p2.gains == suggest_law(p2.robot, p2.design, law=p2.dsc_options.law, dt=2e-3).gains
    assert p1.gains != p2.gains
    b1 = plan_run(RunSpec.from_options(model="two_link_planar", controller="backstepping", duration=0.5, dt=2.5e-4,
                                       control_rate=1000.0))
    want = suggest_backstepping(b1.robot, b1.design, dt=1e-3, x3_law=b1.bs_options.x3_law)
    assert b1.gains == want.gains and b1.suggestion.dt == 1e-3


def test_torque_limit_option_and_rating_reach_mujoco():
    """--torque-limit: 'rated' keeps the model's rating (panda_flex: Franka's 87 / 12 N m), values replace it (as
    MuJoCo's forcerange), 'none' lifts it; a wrong count is refused naming the motors."""
    assert load_robot("panda_flex").torque_limit.tolist() == [87.0] * 4 + [12.0] * 3
    assert np.all(np.isinf(load_robot("single_link").torque_limit))
    p = plan_run(RunSpec.from_options(model="two_link_paper", duration=0.1, torque_limit=(3.0, 4.0)))
    assert p.robot.model.actuator_forcerange[p.robot.actuator_id].tolist() == [[-3.0, 3.0], [-4.0, 4.0]]
    assert np.all(np.isinf(plan_run(RunSpec.from_options(model="two_link_paper", duration=0.1,
                                                         torque_limit="none")).robot.torque_limit))
    with pytest.raises(ConfigError, match="needs 1 or 2 values"):
        plan_run(RunSpec.from_options(model="two_link_paper", duration=0.1, torque_limit=(1.0, 2.0, 3.0)))
    with pytest.raises(ConfigError, match="must be > 0"):
        RunSpec.from_options(model="two_link_paper", torque_limit=(0.0,))


def test_cli_run_writes_saturation_and_applied_peak(tmp_path: Path, capsys):
    """`fjr run` at the defaults writes the saturation fraction and the applied peak into metrics.json."""
    import json
    out = tmp_path / "r"
    assert main(["run", "two_link_paper", "--duration", "0.05", "--backend", "python", "--out", str(out)]) == 0
    met = json.loads((out / "metrics.json").read_text())
    assert met["torque_limit"] == [20.0, 10.0]
    assert 0 < met["saturation_fraction"] <= 1 and met["peak_torque_applied"] <= 20.0
    assert "saturated in" in capsys.readouterr().out


# ----------------------------------------------------------------------------------------- perturbation keys
def test_drive_perturbation_keys_change_mujocos_fields_and_physics():
    """joint.stiffness_cubic is MuJoCo's polynomial tendon spring: the passive torque at deflection x is
    -(K x + k3 x^3) (checked against the formula, and different from the linear spring); joint.rotor_friction is
    the rotor's frictionloss: a motor torque below it leaves the rotor at rest, and the same torque moves the
    frictionless rotor; joint.torque_limit clamps MuJoCo's applied torque."""
    base = load_robot("two_link_paper")
    k3, x = 400.0, 0.1
    hard = apply_changes(base, {"joint1.stiffness_cubic": k3, "joint2.rotor_friction": 0.5,
                                "joint1.torque_limit": 1.5})
    m = hard.model
    t, a = hard.tendon_id[0], hard.actuator_id[0]
    assert m.tendon_stiffnesspoly[t].tolist() == [0.0, k3] and base.model.tendon_stiffnesspoly[t].tolist() == [0, 0]
    K = float(m.tendon_stiffness[t])

    def passive(model):
        d = mujoco.MjData(model)
        d.qpos[hard.link_qpos[0]] = x
        mujoco.mj_forward(model, d)
        return float(d.qfrc_passive[hard.link_dof[0]])

    assert passive(m) == pytest.approx(-(K * x + k3 * x**3), rel=1e-12)
    assert passive(base.model) == pytest.approx(-K * x, rel=1e-12) != pytest.approx(passive(m), rel=1e-3)
    assert m.dof_frictionloss[hard.rotor_dof[1]] == 0.5

    def rotor_moves(model, u):  # 0.2 s of a constant motor torque u, gravity off (the links stay at rest)
        model = copy.deepcopy(model)
        model.opt.gravity[:] = 0.0
        d = mujoco.MjData(model)
        d.ctrl[hard.actuator_id[1]] = u
        mujoco.mj_step(model, d, nstep=200)
        return abs(float(d.qpos[hard.rotor_qpos[1]])) > 1e-4

    assert not rotor_moves(m, 0.3) and rotor_moves(base.model, 0.3) and rotor_moves(m, 0.8)
    d = mujoco.MjData(m)
    d.ctrl[a] = 10.0
    mujoco.mj_step(m, d)
    assert d.actuator_force[a] == 1.5 and m.actuator_forcelimited[a] == 1


def test_drive_keys_in_a_sweep_spec(tmp_path: Path):
    """The keys are usable in `fjr sweep` specs: a sample's plant carries them (the nominal controller does not)."""
    from fjr_mujoco.sweep import SweepConfig, load_spec
    from fjr_mujoco.sweep.runner import build_sample
    spec = tmp_path / "drives.toml"
    spec.write_text('description = "hardening gear, rotor friction, rating"\n[parameters]\n'
                    'joint1.stiffness_cubic = 300.0\njoint2.rotor_friction = 0.2\njoint1.torque_limit = 5.0\n')
    cfg = SweepConfig(run=RunSpec.from_options("two_link_paper", duration=0.05), spec=load_spec(spec))
    run = build_sample(cfg, {"joint1.stiffness_cubic": 300.0, "joint2.rotor_friction": 0.2,
                             "joint1.torque_limit": 5.0}, 0)
    m = run.robot.model
    assert m.tendon_stiffnesspoly[run.robot.tendon_id[0], 1] == 300.0
    assert m.dof_frictionloss[run.robot.rotor_dof[1]] == 0.2
    assert run.robot.torque_limit.tolist() == [5.0, 10.0]  # joint2 keeps its rating
    assert run.plan.robot.torque_limit.tolist() == [20.0, 10.0]


# ------------------------------------------------------------------------------------------------- flexify
URDF_NO_EFFORT = """<robot name="wheel">
  <link name="base"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/>
  </inertial></link>
  <link name="arm"><inertial><origin xyz="0 0 -0.2"/><mass value="1"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="continuous"><parent link="base"/><child link="arm"/><axis xyz="0 1 0"/></joint>
</robot>
"""


def test_flexify_urdf_without_effort_notes_it_and_torque_limit_overrides(tmp_path: Path, capsys):
    """A URDF without <limit effort> gets unlimited motors and a printed note; --torque-limit sets the rating and
    --control-rate writes the arm's rate into the model."""
    src = tmp_path / "wheel.urdf"
    src.write_text(URDF_NO_EFFORT)
    assert main(["flexify", str(src), str(tmp_path / "a" / "wheel.xml"), "--stiffness", "100",
                 "--rotor-inertia", "0.1"]) == 0
    assert "gives no torque limit" in capsys.readouterr().out
    r = load_robot(tmp_path / "a" / "scene.xml")
    assert np.all(np.isinf(r.torque_limit)) and r.control_rate is None
    assert main(["flexify", str(src), str(tmp_path / "b" / "wheel.xml"), "--stiffness", "100",
                 "--rotor-inertia", "0.1", "--torque-limit", "7.5", "--control-rate", "500"]) == 0
    r = load_robot(tmp_path / "b" / "scene.xml")
    assert r.torque_limit.tolist() == [7.5] and r.control_rate == 500.0


def _has_example_robot_data() -> bool:
    try:
        importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        return False
    return True


@pytest.mark.skipif(not _has_example_robot_data(), reason="example-robot-data is not installed")
def test_flexify_copies_the_urdf_effort_limits(tmp_path: Path):
    """`fjr flexify --robot panda`: the Panda URDF's <limit effort> (87 N m joints 1-4, 12 N m joints 5-7) becomes
    the motors' forcerange, and robots.toml's control_rate (Franka's 1 kHz) the model's control_rate."""
    out = tmp_path / "panda.xml"
    assert main(["flexify", "--robot", "panda", str(out)]) == 0
    r = load_robot(tmp_path / "scene.xml")
    assert r.torque_limit.tolist() == [87.0] * 4 + [12.0] * 3
    assert r.control_rate == 1000.0
    m = r.model
    assert not np.any(m.jnt_actfrclimited[m.dof_jntid[r.link_dof]])  # the rating moved to the motors
