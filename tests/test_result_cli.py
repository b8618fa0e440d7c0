"""Result save/load, determinism, and the command line end to end."""

import json
import subprocess
import sys

import numpy as np
import pytest

from fjr_mujoco.cli import main
from fjr_mujoco.controllers import DSCController
from fjr_mujoco.paper import paper_bounds, paper_case
from fjr_mujoco.reference import Sinusoid
from fjr_mujoco.result import Result
from fjr_mujoco.simulate import simulate


def short_run(duration=0.5):
    pc = paper_case("b")
    return simulate(pc.robot, DSCController(1, paper_bounds("b")), Sinusoid(1), duration=duration,
                    disturbance=pc.disturbance)


def test_save_load_roundtrip(tmp_path):
    r = short_run()
    p = r.save(tmp_path / "r.npz")
    back = Result.load(p)
    np.testing.assert_array_equal(back.time, r.time)
    assert set(back.signals) == set(r.signals)
    for k in r.signals:
        np.testing.assert_array_equal(back[k], r[k])
    assert back.meta["model"] == r.meta["model"]


def test_same_inputs_give_bit_identical_files(tmp_path):
    # wall time is the only non-deterministic field; it stays in memory and is not written
    a = short_run().save(tmp_path / "a.npz").read_bytes()
    b = short_run().save(tmp_path / "b.npz").read_bytes()
    assert a == b and len(a) > 10_000


def test_same_command_gives_bit_identical_outputs(tmp_path):
    argv = ["run", "single_link", "--case", "b", "--duration", "1", "--out", str(tmp_path)]
    assert main(argv) == 0
    first = {f: (tmp_path / f).read_bytes() for f in ("result.npz", "metrics.json")}
    assert main(argv) == 0
    assert all((tmp_path / f).read_bytes() == first[f] for f in first)


def test_cli_run_end_to_end(tmp_path, capsys):
    rc = main(["run", "single_link", "--case", "a", "--duration", "6", "--out", str(tmp_path)])
    assert rc == 0
    met = json.loads((tmp_path / "metrics.json").read_text())
    for key in ("max_abs_error", "rms_error", "peak_torque", "theta_hat_final", "diverged"):
        assert key in met
    assert met["diverged"] is False and met["max_abs_error"] < 0.05
    # issue 23 part 4: the theorem's bound at the run's gains, with its verdict (tests/test_guarantee.py: its value)
    tb = met["theorem_bound"]
    assert tb["theorem"].startswith("Theorem 2") and tb["vacuous"] is True and tb["bound_z1"] > 1e3
    assert "Theorem 2 (eq. 58) at these gains" in capsys.readouterr().out
    assert (tmp_path / "tracking.png").stat().st_size > 10_000
    assert Result.load(tmp_path / "result.npz").time.size == 6000


def test_cli_divergence_exits_3_and_keeps_result(tmp_path, capsys):
    rc = main(["run", "single_link", "--initial", "rest", "--duration", "1", "--out", str(tmp_path)])
    assert rc == 3
    assert "DIVERGED at t =" in capsys.readouterr().err
    assert json.loads((tmp_path / "metrics.json").read_text())["diverged"] is True
    assert Result.load(tmp_path / "result.npz").time.size > 0


@pytest.mark.parametrize("argv,match", [
    (["run", "no_such_model"], "model 'no_such_model' is neither"),
    (["run", "single_link", "--case", "c"], "case 'c' is unknown"),
    (["run", "single_link", "--controller", "pid"], "controller 'pid' is unknown"),
    (["run", "single_link", "--gain", "c1=-1"], "c1 must be a finite number > 0"),
    (["run", "single_link", "--gain", "zeta=1"], "unknown gain 'zeta'"),
    (["run", "single_link", "--gain", "c1"], "--gain expects NAME=VALUE"),
    (["run", "single_link", "--initial", "upside_down"], "initial state 'upside_down' is unknown"),
    (["run", "single_link", "--dt", "0.5"], "time step 0.5 s is too large"),
    (["run", "single_link", "--duration", "100", "--dt", "1e-6"], "is 1e+08 physics steps"),
    (["run", "single_link", "--record-every", "0"], "record_every (--record-every) must be a whole number >= 1"),
    (["run", "three_link", "--design-box", "1", "-1"], "(--design-box LO HI) needs finite LO < HI"),
    (["run", "single_link", "--case", "a", "--design-box", "-1", "1"], "(--design-box) needs the automatic bound"),
    (["run", "three_link", "--design-box", "5", "6"], "does not intersect the joint ranges"),
])
def test_cli_bad_input_one_line_exit_2(argv, match, capsys, tmp_path):
    rc = main([*argv, "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2
    assert match in err and "Traceback" not in err and err.count("\n") == 1


def test_cli_malformed_mjcf(tmp_path, capsys):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body>")
    assert main(["run", str(bad), "--out", str(tmp_path)]) == 2
    assert str(bad) in capsys.readouterr().err


def test_console_script_unknown_option():
    p = subprocess.run([sys.executable, "-m", "fjr_mujoco.cli", "run", "single_link", "--bogus"],
                       capture_output=True, text=True)
    assert p.returncode == 2 and "unrecognized arguments: --bogus" in p.stderr and "Traceback" not in p.stderr


def test_cli_panda_runs_about_home_from_the_consistent_state(tmp_path, capsys):
    """fjr run on panda_flex with the printed law's defaults (designed bounds, the rule's gains, dt = 1.08e-8 s): the
    reference is centred on keyframe 'home' (q = 0 lies outside joints 4 and 6), the run starts from the
    consistent state and stays bounded over 1e-4 s (9.2e3 steps). From the 'reference' state the same run
    exceeds the 1e8 N m torque limit in 3 steps (measured), so this checks the defaults, not luck."""
    rc = main(["run", "panda_flex", "--dsc-law", "printed", "--duration", "1e-4", "--transient", "5e-5", "--out",
               str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "keyframe 'home'" in out and "initial state: consistent" in out
    r = Result.load(tmp_path / "result.npz")
    # qd(0) = home + A sin(phase_j), A = 0.5 rad (the default Sinusoid), phase_j = j pi / 4
    home = np.array([0, 0, 0, -1.5708, 0, 1.5708, 0.7854])
    np.testing.assert_allclose(r["qd"][0], home + 0.5 * np.sin(np.arange(7) * np.pi / 4), atol=1e-12)
    assert not r.diverged
