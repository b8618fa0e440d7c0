"""A battery of bad inputs (issue 25): each gives one line ``fjr: error: ...`` (no traceback), a non-zero exit, and
leaves everything the user had as it was; every output is checked before any work.

Read-only file systems: the tests run as root, which ignores file mode bits, so an unwritable folder is simulated
by a path under a regular file (the same probe, :func:`fjr_mujoco.atomic.check_dir_target`, refuses both); the
chmod case runs only as a normal user.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from fjr_mujoco.cli import main

ROOT = Path(__file__).resolve().parents[1]

RIGID = """<mujoco model="rigid2"><compiler angle="radian"/><worldbody>
<body name="a" pos="0 0 1"><joint name="shoulder" type="hinge" axis="0 1 0"/>
<geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.03" mass="2"/>
<body name="b" pos="0.5 0 0"><joint name="elbow" type="hinge" axis="0 1 0"/>
<geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.025" mass="1"/></body></body></worldbody></mujoco>"""
DRIVES = ["--stiffness", "100", "--rotor-inertia", "0.1"]
SPEC_OK = '[parameters]\njoint1.stiffness = {dist = "uniform_rel", range = 0.2}\n'
SWEEP = ["--model", "single_link", "--samples", "2", "--duration", "0.05", "--no-progress", "--workers", "1"]
RUN = ["run", "single_link", "--duration", "0.05", "--backend", "python"]


def fjr(capsys, *argv) -> tuple[int, str, str]:
    rc = main([str(x) for x in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def one_line_error(err: str, *fragments: str) -> None:
    """The error contract: exactly one line on stderr, 'fjr: error: ...', naming what it must name."""
    assert err.count("\n") == 1 and err.startswith("fjr: error: ") and "Traceback" not in err, err
    for f in fragments:
        assert f in err, (f, err)


def snapshot(root: Path) -> dict[str, bytes | None]:
    """Every file (its bytes) and folder (None) under root: what 'nothing the user had changed' compares."""
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None) for p in sorted(root.rglob("*"))}


@pytest.fixture
def rigid(tmp_path: Path) -> Path:
    p = tmp_path / "arm.xml"
    p.write_text(RIGID)
    return p


@pytest.fixture
def spec_ok(tmp_path: Path) -> Path:
    p = tmp_path / "ok.toml"
    p.write_text(SPEC_OK)
    return p


# ---- BAD: data loss in fjr flexify -------------------------------------------------------------------------------
@pytest.mark.parametrize("force", [False, True])
def test_flexify_never_overwrites_its_input(rigid, tmp_path, capsys, force):
    # IN == OUT used to overwrite the rigid arm with exit 0; --force does not change that (the input is never replaced)
    before = snapshot(tmp_path)
    rc, _, err = fjr(capsys, "flexify", rigid, rigid, *DRIVES, *(["--force"] if force else []))
    assert rc == 2
    one_line_error(err, "is the input", str(rigid))
    assert snapshot(tmp_path) == before


def test_flexify_keeps_a_scene_it_did_not_write_unless_forced(rigid, tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "scene.xml").write_text("<mujoco/><!-- the user's own scene -->")
    before = snapshot(tmp_path)
    rc, _, err = fjr(capsys, "flexify", rigid, out / "flex.xml", *DRIVES)
    assert rc == 2
    one_line_error(err, str(out / "scene.xml"), "was not written by fjr flexify", "--force")
    assert snapshot(tmp_path) == before  # neither the scene replaced nor flex.xml written
    # with --force it is replaced (and said so); a rerun then replaces flexify's own files without --force
    rc, printed, _ = fjr(capsys, "flexify", rigid, out / "flex.xml", *DRIVES, "--force")
    assert rc == 0 and "replacing the previous scene.xml" in printed
    assert "written by fjr flexify" in (out / "scene.xml").read_text()
    rc, printed, _ = fjr(capsys, "flexify", rigid, out / "flex.xml", *DRIVES)
    assert rc == 0 and "replacing the previous flex.xml, scene.xml)" in printed


# ---- BAD: outputs that cannot be written -------------------------------------------------------------------------
def test_flexify_out_under_a_file_or_a_folder(rigid, tmp_path, capsys):
    blocker = tmp_path / "blocker"
    blocker.write_text("a regular file")
    (tmp_path / "adir").mkdir()
    before = snapshot(tmp_path)
    # was FileExistsError (OUT under a file) and IsADirectoryError (OUT a folder), after the model was built
    rc, _, err = fjr(capsys, "flexify", rigid, blocker / "flex.xml", *DRIVES)
    assert rc == 2
    one_line_error(err, f"'{blocker}' is a file, not a folder")
    rc, _, err = fjr(capsys, "flexify", rigid, tmp_path / "adir", *DRIVES)
    assert rc == 2
    one_line_error(err, "is a folder; expected a file name")
    assert snapshot(tmp_path) == before


def test_sweep_out_a_file_or_under_one(spec_ok, tmp_path, capsys):
    taken = tmp_path / "taken"
    taken.write_text("the user's file")
    before = snapshot(tmp_path)
    rc, _, err = fjr(capsys, "sweep", spec_ok, *SWEEP, "--out", taken)
    assert rc == 2
    one_line_error(err, f"--out {taken}: is a file; expected a folder")
    # unwritable (the root-proof stand-in for a read-only file system): refused before the nominal design
    rc, _, err = fjr(capsys, "sweep", spec_ok, *SWEEP, "--out", taken / "sweep")
    assert rc == 2
    one_line_error(err, f"'{taken}' is a file, not a folder")
    assert snapshot(tmp_path) == before


def test_run_video_unwritable_is_refused_before_the_simulation(tmp_path, capsys):
    blocker = tmp_path / "blocker"
    blocker.write_text("x")
    out = tmp_path / "run"
    before = snapshot(tmp_path)
    # the video used to fail after the run; now nothing is simulated or written: no result.npz, no folder
    rc, _, err = fjr(capsys, *RUN, "--out", out, "--video", blocker / "v.mp4")
    assert rc == 2
    one_line_error(err, "--video", f"'{blocker}' is a file, not a folder")
    (tmp_path / "vdir.mp4").mkdir()
    rc, _, err = fjr(capsys, *RUN, "--out", out, "--video", tmp_path / "vdir.mp4")
    assert rc == 2
    one_line_error(err, "is a folder; expected a file name")
    assert snapshot(tmp_path) == {**before, "vdir.mp4": None}


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores file mode bits: a 0o555 folder stays writable to it, so "
                    "chmod cannot make it read-only (the under-a-file cases above exercise the same probe)")
def test_read_only_folder_is_refused_before_any_work(rigid, spec_ok, tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        for argv in (["flexify", rigid, ro / "f.xml", *DRIVES], [*RUN, "--out", ro / "run"],
                     [*RUN, "--out", tmp_path / "run", "--video", ro / "v.mp4"],
                     ["sweep", spec_ok, *SWEEP, "--out", ro]):
            rc, _, err = fjr(capsys, *argv)
            assert rc == 2
            one_line_error(err, "Permission denied")
        assert not (tmp_path / "run").exists() and not any(ro.iterdir())
    finally:
        ro.chmod(0o755)


# ---- BAD: impossible seeds ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("command", ["sweep", "compare"])
def test_negative_seed_is_refused_up_front(spec_ok, tmp_path, capsys, command):
    out = tmp_path / "out"
    argv = (["sweep", spec_ok, *SWEEP] if command == "sweep" else
            ["compare", "--models", "single_link", "--controllers", "dsc", "--duration", "0.05"])
    # numpy's default_rng([-1, i]) raised ValueError in a worker and left a half-made folder
    rc, _, err = fjr(capsys, *argv, "--seed", "-1", "--out", out)
    assert rc == 2
    one_line_error(err, "--seed must be a whole number >= 0", "got -1")
    assert not out.exists()


# ---- BAD: studies that cannot succeed ----------------------------------------------------------------------------
@pytest.mark.parametrize("line,message", [
    ("gain.c1 = -3", "c1 must be a finite number > 0"),
    ("nonideal.noise_q1 = -1e-3", "noise_q1 must be finite and >= 0"),
    ("nonideal.control_every = 0", "control_every must be a whole number >= 1"),
    ("payload.mass = -1", "'payload.mass': value must be >= 0"),
])
def test_fixed_invalid_value_is_refused_before_the_first_sample(tmp_path, capsys, line, message):
    spec = tmp_path / "bad.toml"
    spec.write_text(f"[parameters]\n{line}\n")
    out = tmp_path / "out"
    # used to print '0 ok, 2 invalid' and exit 0, the reason only in summary.json
    rc, _, err = fjr(capsys, "sweep", spec, *SWEEP, "--out", out)
    assert rc == 2
    one_line_error(err, str(spec), line.split(" = ")[0], "make every sample invalid", message)
    assert not out.exists()


def test_study_whose_every_sample_is_invalid_exits_non_zero(tmp_path, capsys):
    spec = tmp_path / "neg.toml"  # a range, not a fixed value: found invalid sample by sample
    spec.write_text('[parameters]\njoint1.stiffness = {dist = "uniform", low = -5, high = -1}\n')
    rc, printed, err = fjr(capsys, "sweep", spec, *SWEEP, "--out", tmp_path / "out")
    assert rc == 2 and "0 ok, 0 diverged, 2 invalid" in printed
    one_line_error(err, "every one of the 2 samples is invalid (first: perturbation 'joint1.stiffness': value "
                   "must be > 0")
    assert (tmp_path / "out" / "table.csv").is_file()  # the study's record is still written


# ---- BAD: orphans ------------------------------------------------------------------------------------------------
def _alive(pid: int) -> bool:
    """Running (a zombie waiting for a reaper counts as gone: it holds no memory and runs nothing)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_pool_workers_die_with_a_killed_parent(tmp_path):
    # the sweep's own pool (also compare's): its workers print their pids, then the parent SIGKILLs itself
    script = textwrap.dedent("""
        import os, signal
        from fjr_mujoco.sweep.runner import _make_executor
        ex, _ = _make_executor(2, None)
        pids = {ex.submit(os.getpid).result() for _ in range(8)}
        print(" ".join(map(str, pids)), flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
    """)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    log = tmp_path / "pids.txt"
    with open(log, "w") as fh:  # a file, not a pipe: orphans holding a pipe open would stall the test, not fail it
        p = subprocess.Popen([sys.executable, "-c", script], stdout=fh, stderr=subprocess.STDOUT, env=env)
        assert p.wait(timeout=120) == -signal.SIGKILL, log.read_text()
    pids = [int(x) for x in log.read_text().split()]
    assert pids
    deadline = time.monotonic() + 10
    while any(map(_alive, pids)) and time.monotonic() < deadline:
        time.sleep(0.05)
    # without the pool initializer they lived on, parent PID 1, blocked on their task pipe
    left = [pid for pid in pids if _alive(pid)]
    for pid in left:  # do not leave them behind when the test fails
        os.kill(pid, signal.SIGKILL)
    assert not left, pids


# ---- WEAK --------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("option", ["--duration", "--dt"])
def test_infinite_time_is_called_not_finite(tmp_path, capsys, option):
    rc, _, err = fjr(capsys, *RUN, option, "inf", "--out", tmp_path / "out")
    assert rc == 2
    one_line_error(err, "finite", "got inf")  # was 'must be > 0, got inf'
    assert not (tmp_path / "out").exists()


def test_compare_where_no_pair_can_run_fails_and_a_name_twice_runs_once(tmp_path, capsys):
    out = tmp_path / "out"
    rc, printed, err = fjr(capsys, "compare", "--models", "single_link", "--controllers", "dsc", "dsc",
                           "--duration", "1", "--max-steps", "10", "--out", out)
    assert rc == 2
    one_line_error(err, "none of the 1 pair(s) could run", "over the budget of 10 steps")
    assert "controller(s) named more than once, run once: dsc" in printed
    assert len((out / "table.csv").read_text().splitlines()) == 2  # header + one row: dsc once


def test_empty_sweep_spec_is_refused(tmp_path, capsys):
    spec = tmp_path / "empty.toml"
    spec.write_text('description = "nothing varies"\n')
    for argv in (["sweep", spec, *SWEEP], ["compare", "--models", "single_link", "--spec", spec]):
        rc, _, err = fjr(capsys, *argv, "--out", tmp_path / "out")
        assert rc == 2
        one_line_error(err, "has no [parameters]: every sample would be the same nominal run")
    assert not (tmp_path / "out").exists()


def test_models_folder_missing_a_file_or_holding_a_broken_model(tmp_path, capsys, monkeypatch):
    import fjr_mujoco.robot as robot_mod
    (tmp_path / "file").write_text("x")
    for folder, says in ((tmp_path / "missing", "does not exist"), (tmp_path / "file", "is a file, not a folder")):
        monkeypatch.setattr(robot_mod, "MODELS_DIR", folder)
        rc, _, err = fjr(capsys, "models")
        assert rc == 2  # was exit 0 and an empty list
        one_line_error(err, str(folder), says)
    lib = tmp_path / "lib"
    (lib / "bad").mkdir(parents=True)
    (lib / "bad" / "scene.xml").write_text("<mujoco><worldbody><oops")
    (lib / "noscene").mkdir()
    monkeypatch.setattr(robot_mod, "MODELS_DIR", lib)
    rc, printed, err = fjr(capsys, "models")
    assert rc == 2
    one_line_error(err, "2 of the 2 folders", "bad (", "noscene (no scene.xml)")
    assert "bad              NOT LOADABLE" in printed  # listed, not skipped


URDF = """<robot name="pkgarm"><link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 -0.25"/><mass value="1"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.001"/></inertial>
    <collision><geometry><mesh filename="package://my_arm/meshes/part.stl"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="2" effort="1" velocity="1"/></joint></robot>"""


def test_corrupt_stl_is_replaced_and_a_failure_leaves_no_mesh_folder(tmp_path, capsys):
    meshes = tmp_path / "ws" / "my_arm" / "meshes"
    meshes.mkdir(parents=True)
    (meshes / "part.stl").write_bytes(np.random.default_rng(0).bytes(300))  # no valid STL header or faces
    src = tmp_path / "arm.urdf"
    src.write_text(URDF)
    base = ["flexify", src, tmp_path / "o" / "arm.xml", "--stiffness", "100", "--rotor-inertia", "0.01",
            "--package-path", tmp_path / "ws"]
    # a failure after the meshes were copied (a joint that does not exist) leaves no folder behind
    before = snapshot(tmp_path)
    rc, _, err = fjr(capsys, *base, "--joints", "no_such_joint")
    assert rc == 2
    one_line_error(err, "no_such_joint")
    assert snapshot(tmp_path) == before
    # as the README says: a mesh MuJoCo cannot read is replaced by simple geometry, with a warning naming it
    rc, printed, _ = fjr(capsys, *base)
    assert rc == 0
    assert "WARNING: replaced mesh(es)" in printed and "part.stl (MuJoCo cannot read it" in printed


def test_flexify_timestep_warning_says_what_fjr_run_needs(rigid, tmp_path, capsys):
    rc, printed, _ = fjr(capsys, "flexify", rigid, tmp_path / "o" / "f.xml", *DRIVES, "--timestep", "1")
    assert rc == 0
    warning = next(line for line in printed.splitlines() if "WARNING" in line)
    # was '... = 65.8 <= 0.2', a false inequality; now the value and the limit it breaks
    assert "<= 0.2" not in warning and "which fjr run needs to be at most 0.2" in warning
    assert "a timestep of at most" in warning


def test_compare_table_holds_no_wall_clock_time(tmp_path, capsys):
    # the compute time (wall clock) goes to timings.csv, so table.csv is byte-identical between two runs
    tables = []
    for name in ("a", "b"):
        rc, _, _ = fjr(capsys, "compare", "--models", "single_link", "--controllers", "dsc", "--duration", "0.05",
                       "--out", tmp_path / name)
        assert rc == 0
        tables.append((tmp_path / name / "table.csv").read_bytes())
        timings = (tmp_path / name / "timings.csv").read_text().splitlines()
        assert timings[0] == "model,controller,compute_us" and float(timings[1].split(",")[2]) > 0
    assert tables[0] == tables[1] and b"compute" not in tables[0]


def test_sigint_while_writing_a_complete_run_says_so(tmp_path, capsys, monkeypatch):
    import fjr_mujoco.plots
    from fjr_mujoco.result import Result

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(fjr_mujoco.plots, "plot_tracking", interrupted)  # Ctrl-C after result and metrics
    out = tmp_path / "run"
    rc, _, err = fjr(capsys, *RUN, "--out", out)
    assert rc == 130
    assert err.count("\n") == 1 and "interrupted while writing the outputs of a complete run" in err
    assert f"written {out / 'result.npz'}, {out / 'metrics.json'}; not written {out / 'tracking.png'}" in err
    assert Result.load(out / "result.npz").interrupted is False  # complete, and the message says why it is kept


def test_mujoco_warnings_go_to_the_output_folder_not_the_current_one(tmp_path, monkeypatch):
    import argparse

    import mujoco

    from fjr_mujoco.cli import MUJOCO_WARNINGS_LOG, mujoco_warning_handler

    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out"
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(mujoco_warning_handler(argparse.Namespace(command="run", out=str(out))))
    try:
        m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><joint/><geom size=".1"/></body>'
                                           '</worldbody></mujoco>')
        d = mujoco.MjData(m)
        d.qvel[:] = np.nan  # MuJoCo warns: "Nan, Inf or huge value in QVEL"
        mujoco.mj_step(m, d)
    finally:
        mujoco.set_mju_user_warning(previous)
    assert "QVEL" in (out / MUJOCO_WARNINGS_LOG).read_text()
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


# Compiles DSC's callback afresh in a temporary folder on every run, warm cache or not (16 s cold, the same warm):
# in the slow step (.ci/run). The default run covers the claim in two parts: tests/test_cache.py::
# test_unwritable_cache_falls_back_to_a_temporary_folder (a generated module under an unwritable FJR_CACHE_DIR is
# compiled from a temporary folder, with one note naming the folder and the way out, the blocking file untouched)
# and tests/test_fast_baselines.py::test_fjr_run_says_the_compiled_loop_is_used (`fjr run` runs a generated module
# on the compiled loop and says so).
@pytest.mark.slow
def test_unwritable_compile_cache_runs_compiled_and_says_so_once(tmp_path, capsys, monkeypatch):
    """FJR_CACHE_DIR under a regular file (unwritable even for root): `fjr run` still runs on the compiled loop,
    from a temporary folder, with one note naming the folder and the way out, and exit 0; the file is untouched.
    (A damaged cached module is rebuilt with a note: tests/test_cache.py.)"""
    from fjr_mujoco.compiled import codegen
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("mine")
    monkeypatch.setenv("FJR_CACHE_DIR", str(blocker / "cache"))
    monkeypatch.setattr(codegen, "_FALLBACK", None)
    monkeypatch.setattr(codegen, "_CALLBACKS", {})  # as a new process: nothing compiled or imported yet
    monkeypatch.setattr(codegen, "_ENTRIES", {})
    for name in [m for m in sys.modules if m.startswith(("fjr_cb_", "fjr_law_"))]:
        monkeypatch.delitem(sys.modules, name)
    code, out, err = fjr(capsys, "run", "single_link", "--duration", "0.05", "--out", str(tmp_path / "run"))
    assert code == 0, err
    notes = [line for line in err.splitlines() if "not writable" in line]
    assert len(notes) == 1 and str(blocker / "cache") in notes[0] and "--backend python" in notes[0]
    assert "Traceback" not in err and "compiled loop" in out
    assert blocker.read_text() == "mine"
