"""Batched closed loops (fjr_mujoco.compiled.batch) against one-at-a-time compiled runs: bit for bit.

MuJoCo's batch documents that its results are bit-identical to one MjData per simulation; the members' laws run
the same compiled code on their own buffers, so every record, peak |u|, divergence and warning count must be
exactly equal (no tolerance). Members are perturbed single-link plants (stiffness drawn from a seeded generator),
3 s at dt = 1 ms, one of them made to diverge early (K = 1e7, dt omega ~ 4) and one late (K small enough
for the printed gains to lose the loop within 3 s).
"""

from __future__ import annotations

import numpy as np
import pytest

from fjr_mujoco.compiled.batch import simulate_batch
from fjr_mujoco.controllers import DSCController
from fjr_mujoco.controllers.nonideal import NonIdeal, NonIdealController
from fjr_mujoco.errors import ConfigError
from fjr_mujoco.paper import paper_bounds, paper_case
from fjr_mujoco.perturb import apply_changes
from fjr_mujoco.reference import Sinusoid
from fjr_mujoco.simulate import DivergenceLimits, simulate

DURATION = 3.0  # [s]


def _members():
    pc = paper_case("a")
    rng = np.random.default_rng(0)
    robots = [apply_changes(pc.robot, {"joint1.stiffness": float(k)}) for k in rng.uniform(2.0, 8.0, 5)]
    stiff = robots[2].with_timestep(1e-3)
    stiff.model.tendon_stiffness[stiff.tendon_id] = 1e7
    robots[2] = stiff
    return robots


def _make():
    return DSCController(1, paper_bounds("a"))


@pytest.fixture(scope="module")
def runs():
    robots = _members()
    ref = Sinusoid(1)
    batch = simulate_batch(robots, [_make() for _ in robots], ref, duration=DURATION, nthread=2,
                           metas=[{"sample": i} for i in range(len(robots))], chunk=1000)
    alone = [simulate(rb, _make(), ref, duration=DURATION, backend="compiled", meta={"sample": i})
             for i, rb in enumerate(robots)]
    return batch, alone


def test_batch_equals_one_at_a_time(runs):
    batch, alone = runs
    outcomes = set()
    for b, a in zip(batch, alone, strict=True):
        np.testing.assert_array_equal(b.time, a.time)
        assert b.signals.keys() == a.signals.keys()
        for k in a.signals:
            np.testing.assert_array_equal(b[k], a[k], err_msg=k)
        for k in a.meta:
            if k not in ("wall_time_s", "backend_notes"):
                assert b.meta[k] == a.meta[k], k
        outcomes.add("diverged" if a.diverged else "ran")
    assert outcomes == {"diverged", "ran"}  # the comparison covers both kinds of member
    assert batch[2].diverged and batch[2].time[-1] < 0.01


def test_noisy_members_batch_as_they_run_alone():
    """Members in the non-ideal sensing wrapper (sensor noise drawn in Python between chunks, from each member's own
    seeded Generator, a period of delay) give in a batch what each gives alone, bit for bit: the batch draws every
    member's noise before each of its chunks, as the lone loop does before each of its own (chunks of 3 steps here
    against the lone loop's 500-step first chunk: the draws do not depend on where chunks end). With the divergence
    limits off, the stiff member ends in MuJoCo's bad acceleration (at 7 ms, as in
    test_fastpath.py::test_same_bad_acceleration_behaviour) in a chunk after the first, and is replayed over that
    chunk with the noise it had. Another seed gives another run (the equality is not vacuous)."""
    robots = _members()
    spec = NonIdeal(noise_q1=2e-5, noise_dq2=2e-4, delay=1)

    def make(seed: int):
        return NonIdealController(_make(), spec, np.random.default_rng(seed))

    ref = Sinusoid(1)
    off = DivergenceLimits(angle=np.inf, rate=np.inf, torque=np.inf)
    batch = simulate_batch(robots, [make(10 + i) for i in range(len(robots))], ref, duration=0.8, nthread=2,
                           chunk=3, limits=off)
    alone = [simulate(rb, make(10 + i), ref, duration=0.8, backend="compiled", limits=off)
             for i, rb in enumerate(robots)]
    for b, a in zip(batch, alone, strict=True):
        np.testing.assert_array_equal(b.time, a.time)
        assert b.signals.keys() == a.signals.keys()
        for k in a.signals:
            np.testing.assert_array_equal(b[k], a[k], err_msg=k)
        assert b.divergence == a.divergence and b.meta["mujoco_warnings"] == a.meta["mujoco_warnings"]
    stiff = batch[2]
    assert stiff.divergence.signal == "qacc" and stiff.time.size > 3  # stopped after the first chunk
    assert not any(r.diverged for r in batch[:2] + batch[3:])
    other = simulate(robots[0], make(99), ref, duration=0.8, backend="compiled")
    assert not np.array_equal(other["q1_meas"], batch[0]["q1_meas"])


def test_batch_refuses_what_cannot_be_compiled():
    robots = _members()[:2]
    with pytest.raises(ConfigError, match="dt"):
        simulate_batch([robots[0], robots[1].with_timestep(5e-4)], [_make(), _make()], Sinusoid(1), duration=0.1)
    with pytest.raises(ConfigError, match="one each"):
        simulate_batch(robots, [_make()], Sinusoid(1), duration=0.1)


def test_batch_with_disturbances_equals_one_at_a_time():
    """Per-member disturbances (the paper's case b on one member, a sweep-style one on another, none on the third)."""
    from fjr_mujoco.perturb import make_disturbance
    pc = paper_case("b")
    robots = [pc.robot, _members()[0], _members()[1]]
    dists = [pc.disturbance, make_disturbance(robots[1], {"joint1.f1_bias": 0.2, "joint1.f2_cos": -0.3}), None]
    ref = Sinusoid(1)
    make = lambda: DSCController(1, paper_bounds("b", "assumption3"))  # noqa: E731
    batch = simulate_batch(robots, [make() for _ in robots], ref, duration=1.0, disturbances=dists, nthread=2)
    for rb, dist, b in zip(robots, dists, batch, strict=True):
        a = simulate(rb, make(), ref, duration=1.0, backend="compiled", disturbance=dist)
        for k in a.signals:
            np.testing.assert_array_equal(b[k], a[k], err_msg=k)
        assert b.meta["disturbance"] == a.meta["disturbance"]
