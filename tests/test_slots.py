"""The named layouts a kernel builder and its compiled law share (fjr_mujoco.compiled.slots)."""

from __future__ import annotations

import numpy as np
import pytest

from fjr_mujoco.compiled.laws import backstepping as bs
from fjr_mujoco.compiled.laws import baselines, dsc
from fjr_mujoco.compiled.slots import Layout, N, at, joints
from fjr_mujoco.errors import ConfigError

L = Layout("test", (("a", 1), ("v", N), ("b", 2), ("w", N), ("c", 1)))


def test_places_move_with_n():
    assert L.slot("a") == 0 and L.at("v") == (1, 0) and L.at("b") == (1, 1) and L.at("w") == (3, 1)
    assert L.at("c") == (3, 2) and L.end() == (4, 2) and L.size(3) == 10 and L.joints(10) == 3
    assert at.py_func(L.at("c"), 3) == 9 and L.span("w", 3) == slice(6, 9)
    with pytest.raises(ValueError, match="moves with n"):
        L.slot("c")
    with pytest.raises(ValueError, match="no n gives 11 words"):
        L.joints(11)


def test_pack_fills_every_word_once():
    p = L.pack(2, dict(a=1.0, v=[2.0, 3.0], b=[4.0, 5.0], w=np.array([6.0, 7.0]), c=8.0))
    np.testing.assert_array_equal(p, np.arange(1.0, 9.0))
    np.testing.assert_array_equal(joints.py_func(p, L.at("w"), 2), [6.0, 7.0])
    with pytest.raises(ConfigError, match=r"missing \['c'\], unknown \['d'\]"):
        L.pack(2, dict(a=1.0, v=[2.0, 3.0], b=[4.0, 5.0], w=[6.0, 7.0], d=8.0))
    with pytest.raises(ConfigError, match="field 'v' needs 2 values for n = 2, got 3"):
        L.pack(2, dict(a=1.0, v=[2.0, 3.0, 0.0], b=[4.0, 5.0], w=[6.0, 7.0], c=8.0))
    with pytest.raises(ValueError, match="appears twice"):
        Layout("bad", (("a", 1), ("a", N)))


def test_the_laws_layouts_keep_their_places():
    """The places the laws read before the names (the compiled digests pin the results; these pin the words)."""
    n = 3
    assert (dsc.P_C2, dsc.P_PHI0, dsc.P_A3, dsc.P_W) == (1, 15, 30, 36)
    assert at.py_func(dsc.P_B2, n) == 36 + n and at.py_func(dsc.P_BC, n) == 37 + n + 3 * n + 7
    # + the command limits (issue 22 part 4): 7 words and 2 a joint of parameters (after bc), xi1..xi3 in the state
    assert dsc.PARAMS.size(n) == 45 + 4 * n + 7 + 2 * n and dsc.STATE.size(n) == 3 * n + 1 + 3 * n
    assert at.py_func(dsc.P_LIMITED, n) == 38 + 4 * n + 7 and at.py_func(dsc.P_B3, n) == 45 + 4 * n + 7 + 2 * n - 1
    assert at.py_func(dsc.G_EXTRA, n) == 10 * n + 3
    assert bs.PARAMS.slot("ff") == 15 and at.py_func(bs.P_C4, n) == 16 + n and at.py_func(bs.P_B, n) == 43 + n
    assert bs.INPUT.size(n) == 8 * n + 1 + 16 + n
    cf = baselines.CONSTANTS["command_filtered"]
    assert at.py_func(baselines.CF_PHI, n) == 8 * n + 4 and at.py_func(baselines.CF_DECAY, n) == 8 * n + 10
    assert cf.size(n) == 11 * n + 10 and baselines.HEADER.size(n) == 8
    assert baselines.CF_STATE.size(n) == 9 * n and at.py_func(baselines.CF_S_XI, n) == 6 * n
    assert at.py_func(baselines.CF_G_V1, n) == 4 * n and baselines.SIGNALS["command_filtered"].size(n) == 6 * n


def test_blocks_of_k_words_a_joint():
    s = Layout("block", (("a", 1), ("m", "3n"), ("b", 1)))
    assert s.at("b") == (1, 3) and s.size(2) == 8
    np.testing.assert_array_equal(s.pack(2, dict(a=0.0, m=np.ones((3, 2)), b=7.0)), [0, 1, 1, 1, 1, 1, 1, 7])
    with pytest.raises(ValueError, match="give an int >= 0, N or '<k>n'"):
        Layout("bad", (("a", "n2"),))
