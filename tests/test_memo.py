"""The on-disk memo of the set-up (fjr_mujoco.memo): a stored bound design is the computed one, bit for bit; an
edited model, another argument or a damaged entry is never served from the store."""

from __future__ import annotations

import pickle
from dataclasses import asdict

import numpy as np
import pytest

from fjr_mujoco import design as design_mod
from fjr_mujoco import memo
from fjr_mujoco.design import design_bounds
from fjr_mujoco.perturb import apply_changes
from fjr_mujoco.robot import load_robot
from fjr_mujoco.tuning import link_modes


@pytest.fixture()
def store(tmp_path, monkeypatch):
    monkeypatch.setenv("FJR_CACHE_DIR", str(tmp_path))
    return tmp_path / memo.SUBFOLDER


def _equal(x, y) -> bool:
    """Deep equality, every number exactly (NaN equal to NaN)."""
    if isinstance(x, dict):
        return isinstance(y, dict) and x.keys() == y.keys() and all(_equal(x[k], y[k]) for k in x)
    if isinstance(x, (list, tuple)):
        return isinstance(y, (list, tuple)) and len(x) == len(y) and all(map(_equal, x, y))
    if isinstance(x, (float, np.ndarray, np.floating)):
        return np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)
    return x == y


def _same(a, b) -> bool:
    return _equal(asdict(a), asdict(b))


def _entries(store, kind):
    return sorted((store / kind).glob("*.pkl"))


def test_stored_design_is_the_computed_one_and_is_read_back(store, monkeypatch):
    robot = load_robot("two_link_planar")
    first = design_bounds(robot, n_samples=64)
    assert len(_entries(store, "design")) == 1
    calls = []
    real = design_mod._design_bounds
    monkeypatch.setattr(design_mod, "_design_bounds", lambda *a, **k: calls.append(1) or real(*a, **k))
    again = design_bounds(robot, n_samples=64)
    assert calls == [] and _same(first, again)  # read, not sampled again
    assert _same(first, real(robot, again.box, 64, 0, 0.2, "lp", 0.0, 0.0, None))  # and it is what sampling gives
    modes = link_modes(robot, first)
    assert link_modes(robot, first) == modes and len(_entries(store, "link_modes")) == 1


def test_another_model_or_argument_is_a_new_entry(store):
    """A stiffer drive (an edited model), another seed or another box: each a new key, and a design that differs
    from the stored one (so a stale read would show)."""
    robot = load_robot("two_link_planar")
    base = design_bounds(robot, n_samples=64)
    k = robot.stiffness
    stiffer = apply_changes(robot, {"joint1.stiffness": 2 * k[0], "joint2.stiffness": 2 * k[1]})
    other = design_bounds(stiffer, n_samples=64)
    assert other.k2 == pytest.approx(2 * base.k2, rel=1e-12) and not _same(base, other)
    seeded = design_bounds(robot, n_samples=64, seed=5)
    boxed = design_bounds(robot, n_samples=64, q_range=(-0.5, 0.5))
    assert not _same(base, seeded) and not _same(base, boxed)
    assert len(_entries(store, "design")) == 4


def test_a_damaged_entry_is_computed_again(store):
    robot = load_robot("two_link_planar")
    base = design_bounds(robot, n_samples=64)
    (entry,) = _entries(store, "design")
    entry.write_bytes(entry.read_bytes()[:40])  # a truncated write
    again = design_bounds(robot, n_samples=64)
    assert _same(base, again)
    assert pickle.loads(entry.read_bytes()).theta == base.theta  # rewritten whole


def test_unwritable_store_still_designs(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    monkeypatch.setenv("FJR_CACHE_DIR", str(blocker / "cache"))  # under a regular file: nothing can be written
    d = design_bounds(load_robot("single_link"), n_samples=64)
    assert np.isfinite(d.theta) and blocker.read_text() == "x"


def test_feedforward_fit_is_stored_and_is_the_computed_one(store, monkeypatch):
    """feedforward_design's LP fit (memo kind feedforward_phi0) is read back on the second call, equals a fresh fit
    bit for bit, and another design box is a new entry (a stale fit would give the wrong theta0 there)."""
    from fjr_mujoco import tuning
    robot = load_robot("two_link_planar")
    des = design_bounds(robot, n_samples=64)
    first = tuning.feedforward_design(robot, des)
    assert len(_entries(store, "feedforward_phi0")) == 1
    calls = []
    real = tuning._feedforward_phi0
    monkeypatch.setattr(tuning, "_feedforward_phi0", lambda *a: calls.append(1) or real(*a))
    again = tuning.feedforward_design(robot, des)
    assert calls == [] and _same(first, again)
    t0, p0 = real(robot, des)
    assert _equal(asdict(again.phi0), asdict(p0)) and again.theta0 == (1.0 + des.settings["margin"]) * t0
    wider = design_bounds(robot, n_samples=64, v_max=2 * float(np.max(des.box.v_max)))
    ffw = tuning.feedforward_design(robot, wider)
    assert calls == [1] and len(_entries(store, "feedforward_phi0")) == 2  # fitted anew, not served the first box's
    assert ffw.theta0 == (1.0 + des.settings["margin"]) * real(robot, wider)[0] != first.theta0
