"""The compiled rigid-body dynamics (fjr_mujoco.fast_dynamics) against Pinocchio, on every model.

Both sides evaluate the same recursions in double precision; the sums are ordered differently, so they agree to
rounding: measured <= 5e-15 relative (the directional derivative on single_link, whose terms cancel most). The
bound RTOL = 1e-12 is relative to the largest entry of Pinocchio's result, with three orders of headroom, while
a mass off by 1e-6 or a wrong joint axis (the mutation tests) misses it by far.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from _models import INLINE

from fjr_mujoco.compiled import dynamics as fd
from fjr_mujoco.dynamics import LinkDynamics
from fjr_mujoco.errors import ConfigError
from fjr_mujoco.robot import MODELS_DIR, load_robot, robot_from_xml_string

RTOL = 1e-12
N_STATES = 10
SHIPPED = sorted(MODELS_DIR.glob("*/scene.xml"))
KEYS = [pytest.param(p, id=p.parent.name) for p in SHIPPED] + [pytest.param(k, id=k) for k in INLINE]


def _load(key):
    return load_robot(key) if isinstance(key, Path) else robot_from_xml_string(INLINE[key])


def _rel(x, ref) -> float:
    return float(np.max(np.abs(np.asarray(x) - ref)) / np.max(np.abs(ref)))


def _pin_order(model, data, perm, q, v, a, j):
    """Pinocchio's rnea, crba, gravity and T_q v + T_v a + M j at robot-order q, v, a, j (perm: pin q index of
    robot joint i), back in robot order."""
    def to(x):
        out = np.empty(len(x))
        out[perm] = x
        return out

    qp, vp, ap, jp = to(q), to(v), to(a), to(j)
    tau = pin.rnea(model, data, qp, vp, ap)[perm]
    M = pin.crba(model, data, qp)
    M = np.triu(M) + np.triu(M, 1).T
    g = pin.computeGeneralizedGravity(model, data, qp)[perm]
    dq, dv, da = pin.computeRNEADerivatives(model, data, qp, vp, ap)
    da = np.triu(da) + np.triu(da, 1).T
    d = (dq @ vp + dv @ ap + da @ jp)[perm]
    return tau, M[np.ix_(perm, perm)], g, d


def _compiled(dp, n, q, v, a, j):
    ws = np.zeros(fd.workspace_size(n))
    tau, g, tau2, d = (np.zeros(n) for _ in range(4))
    M = np.zeros((n, n))
    fd.rnea(dp, ws, q, v, a, tau, True)
    fd.rnea(dp, ws, q, np.zeros(n), np.zeros(n), g, True)
    fd.crba(dp, ws, q, M)
    fd.rnea_dir(dp, ws, q, v, a, v, a, j, tau2, d)
    return tau, M, g, d, tau2


def _check(model, perm, dp, rng, *, states=N_STATES):
    data = model.createData()
    n = model.nq
    worst = 0.0
    for _ in range(states):
        q = rng.uniform(-np.pi, np.pi, n)
        v, a, j = (rng.uniform(-3.0, 3.0, n) for _ in range(3))
        ref = _pin_order(model, data, perm, q, v, a, j)
        got = _compiled(dp, n, q, v, a, j)
        worst = max(worst, *(_rel(x, r) for x, r in zip(got[:4], ref, strict=True)), _rel(got[4], ref[0]))
        assert np.array_equal(got[1], got[1].T)
    return worst


@pytest.mark.parametrize("key", KEYS)
def test_matches_pinocchio(key):
    """rnea, crba (M), gravity and the directional derivative on the link-side model the baselines use."""
    dyn = LinkDynamics(_load(key))
    dp = fd.model_params(dyn.model, dyn._perm)
    assert _check(dyn.model, dyn._perm, dp, np.random.default_rng(7)) <= RTOL


def _tree_model(rng) -> pin.Model:
    """A branching tree (j1 -> j2 -> j3 and j1 -> j4, depth-first as Pinocchio's crba requires), RZ and
    unaligned axes, random placements and inertias: not a chain (the CRBA's zero blocks, the RNEA's force sums
    from two children)."""
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.3, -0.2, -9.81]), np.zeros(3))

    def place():
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        return pin.SE3(pin.Quaternion(*quat).toRotationMatrix(), rng.uniform(-0.4, 0.4, 3))

    def inertia():
        A = rng.normal(size=(3, 3))
        return pin.Inertia(float(rng.uniform(0.2, 2.0)), rng.uniform(-0.2, 0.2, 3), A @ A.T * 0.05 + 0.01 * np.eye(3))

    def axis():
        u = rng.normal(size=3)
        return u / np.linalg.norm(u)

    j1 = model.addJoint(0, pin.JointModelRZ(), place(), "j1")
    j2 = model.addJoint(j1, pin.JointModelRevoluteUnaligned(axis()), place(), "j2")
    j3 = model.addJoint(j2, pin.JointModelRevoluteUnaligned(axis()), place(), "j3")
    j4 = model.addJoint(j1, pin.JointModelRevoluteUnaligned(axis()), place(), "j4")
    for jid in (j1, j2, j3, j4):
        model.appendBodyToJoint(jid, inertia(), pin.SE3.Identity())
    return model


def test_tree_and_permutation_match_pinocchio():
    """A tree, and a robot order that is not Pinocchio's (perm reversed and shuffled)."""
    rng = np.random.default_rng(3)
    model = _tree_model(rng)
    for perm in (np.arange(4), np.array([3, 2, 1, 0]), np.array([2, 0, 3, 1])):
        dp = fd.model_params(model, perm)
        assert _check(model, perm, dp, rng) <= RTOL


def _mutated(dp, n, joint: int, word: int, value=None, scale=None) -> np.ndarray:
    out = dp.copy()
    at = fd.HEAD + fd.JOINT * joint + word
    out[at] = value if value is not None else out[at] * scale
    return out


@pytest.mark.parametrize("what", ["mass", "inertia", "axis", "placement", "gravity"])
def test_wrong_parameters_fail(what):
    """The comparison can fail: a mass, an inertia entry or gravity off by 1e-6 relative, a permuted joint axis
    or a joint placement shifted by 1 mm each miss RTOL by orders of magnitude."""
    dyn = LinkDynamics(load_robot("three_link"))
    dp = fd.model_params(dyn.model, dyn._perm)
    n = dyn.n
    if what == "mass":
        bad = _mutated(dp, n, 2, fd.MASS, scale=1 + 1e-6)  # joint 1's frame origin sits on joint 0's axis
    elif what == "inertia":
        bad = _mutated(dp, n, 2, fd.IO + 4, scale=1 + 1e-6)
    elif what == "axis":
        bad = dp.copy()
        at = fd.HEAD + fd.JOINT * 1 + fd.AXIS
        bad[at:at + 3] = np.roll(bad[at:at + 3], 1)
    elif what == "placement":
        bad = _mutated(dp, n, 2, fd.POS, value=dp[fd.HEAD + fd.JOINT * 2 + fd.POS] + 1e-3)
    else:
        bad = dp.copy()
        bad[1:4] *= 1 + 1e-6
    assert _check(dyn.model, dyn._perm, bad, np.random.default_rng(7), states=3) > 1e3 * RTOL


def test_ldlt_without_pivoting_matches_numpy():
    """_sx_numba.factor/solve (L D L^T, reciprocal pivots: the generated laws' solves with M) on plain floats:
    symmetric positive definite matrices like M, solved to numpy's accuracy (1e-12 relative: cond <= ~50 here).
    They read M's lower triangle only (garbage above the diagonal changes nothing), and an entry below it off by
    1e-6 moves the solution by far more than that accuracy (~1e-7 against <= 1e-12)."""
    from fjr_mujoco.compiled import sx_numba as sxn
    rng = np.random.default_rng(5)
    for n in (1, 2, 3, 7):
        for _ in range(5):
            R = rng.normal(size=(n, n))
            A = R @ R.T + n * np.eye(n)
            b = rng.normal(size=n)
            x = np.array(sxn.solve(sxn.factor(A.tolist()), b.tolist()))
            np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-12, atol=1e-12 * np.max(np.abs(x)))
            upper = A + np.triu(rng.normal(size=(n, n)), 1)
            assert np.array_equal(np.array(sxn.solve(sxn.factor(upper.tolist()), b.tolist())), x)
            if n > 1:
                wrong = A.copy()
                wrong[n - 1, 0] += 1e-6
                assert np.max(np.abs(np.array(sxn.solve(sxn.factor(wrong.tolist()), b.tolist())) - x)) > 1e-9


def test_only_revolute_joints_are_accepted():
    model = pin.Model()
    model.addJoint(0, pin.JointModelPX(), pin.SE3.Identity(), "slider")
    with pytest.raises(ConfigError, match="slider.*only revolute"):
        fd.model_params(model, [0])
