"""Compiled runs are bit-identical to the stored digests made before the compiled wing was moved into
``fjr_mujoco/compiled/`` (``tools/compiled_digests.py write``, commit afa6656's code).

A digest is the SHA-256 of every recorded signal, the time vector, the per-step peak torque and the divergence
event of a short run through the run builder (``tools/compiled_digests.py`` says which). Bit-identity is a fair
demand on the CPU the digests were made on: the compiled code is deterministic, and the redesign moved code
without changing an operation. On another CPU the baselines' fused multiply-adds may round differently
(``fastmath={'contract'}``), so there the test compares the stored summary numbers instead, within 1e-9 relative
(rounding differences of ~1e-16 grown over a few hundred milliseconds of a stable loop stay far below that; a
changed law moves them by far more: see test_a_changed_run_changes_its_digest).

The full set (5 models x 8 controllers) is checked by hand with ``python tools/compiled_digests.py check``; the
suite checks the single-link cases and two two-link ones, whose kernels other tests compile anyway.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("compiled_digests", ROOT / "tools" / "compiled_digests.py")
digests = importlib.util.module_from_spec(spec)
sys.modules["compiled_digests"] = digests
spec.loader.exec_module(digests)

STORED = json.loads(digests.DIGEST_FILE.read_text())
SAME_CPU = STORED["cpu"] == digests.cpu_name()
CASES = [c for c in digests.cases() if c[1] == "single_link"] + \
    [c for c in digests.cases() if c[0] in ("two_link_paper/dsc", "two_link_paper/backstepping")]


def assert_matches(got: dict, want: dict) -> None:
    if SAME_CPU:
        assert got["sha256"] == want["sha256"]
        return
    assert got["rows"] == want["rows"] and got["event"] == want["event"]
    for key in ("max_abs_z1", "final_q1", "final_u"):
        np.testing.assert_allclose(got[key], want[key], rtol=1e-9, atol=1e-12, err_msg=key)


@pytest.mark.parametrize("cid,model,controller", CASES, ids=[c[0] for c in CASES])
def test_compiled_run_is_the_stored_one(cid, model, controller):
    assert_matches(digests.digest(digests.run_case(model, controller)), STORED["cases"][cid])


def test_a_changed_run_changes_its_digest():
    """The check can fail: the same single-link DSC run with one gain changed by 1e-6 relative (c1) has another
    digest and moves max |z1| by more than the cross-CPU tolerance."""
    from fjr_mujoco.run import RunSpec, build_run, plan_run
    base = plan_run(RunSpec.from_options(model="single_link", controller="dsc", duration=digests.MODELS["single_link"],
                                         backend="compiled"))
    c1 = base.gains.c1
    plan = plan_run(RunSpec.from_options(model="single_link", controller="dsc", duration=digests.MODELS["single_link"],
                                         backend="compiled", gain=(("c1", c1 * (1 + 1e-6)),)))
    got = digests.digest(build_run(plan).simulate())
    want = STORED["cases"]["single_link/dsc"]
    assert got["sha256"] != want["sha256"]
    with pytest.raises(AssertionError):
        np.testing.assert_allclose(got["max_abs_z1"], want["max_abs_z1"], rtol=1e-9, atol=1e-12)
