"""The sweep's batched records (fjr_mujoco.sweep.store): resume after lost or damaged task files, the migration of
per-sample folders, the bounded number of tasks in flight, the reused model copies against fresh ones."""

import copy
import json
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from fjr_mujoco.errors import OutputError
from fjr_mujoco.perturb import apply_changes
from fjr_mujoco.result import write_json
from fjr_mujoco.robot import load_robot
from fjr_mujoco.run import RunSpec
from fjr_mujoco.sweep import SweepConfig, parse_spec, run_sweep, worst
from fjr_mujoco.sweep.store import chunks, load_records, record_line, scan
from fjr_mujoco.sweep.tables import Summary

REL = {"dist": "uniform_rel", "range": 0.2}
# plant parameters only: every sample compiles, so a task's samples share one mujoco.batch (the sweep's fast path)
SPEC = {"parameters": {"joint1": {"stiffness": REL, "rotor_inertia": REL,
                                  "link_mass_scale": {"dist": "uniform", "low": 0.8, "high": 1.2}},
                       "payload": {"mass": {"dist": "uniform", "low": 0.0, "high": 0.1}}}}
N, BATCH = 8, 2  # four task files of two samples


def _cfg():
    return SweepConfig(run=RunSpec.from_options("single_link", duration=0.2, transient=0.1), spec=parse_spec(SPEC),
                       seed=4)


def _sweep(out, **kw):
    return run_sweep(_cfg(), N, out, executor=ThreadPoolExecutor(1), progress=False, figures=False, batch=BATCH, **kw)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted sweep: its folder and table bytes."""
    out = tmp_path_factory.mktemp("full")
    _sweep(out)
    return out, (out / "table.csv").read_bytes(), (out / "summary.json").read_bytes()


def _copy(src, dst):
    import shutil
    shutil.copytree(src, dst)
    return dst


def test_one_file_per_task(reference):
    out, _, _ = reference
    names = sorted(p.name for p in (out / "records").iterdir())
    assert names == ["000000000-000000001.jsonl", "000000002-000000003.jsonl", "000000004-000000005.jsonl",
                     "000000006-000000007.jsonl"]
    assert [r["index"] for r in load_records(out)] == list(range(N))


def test_lost_and_cut_task_files_rerun_with_a_note(reference, tmp_path, capsys):
    """A deleted file (a task in flight at a kill) and one cut mid-line (disk damage) are run again; the other
    files are not touched (nothing run twice) and the table and summary are byte-identical to the uninterrupted
    run's. The cut file is kept as .damaged with a one-line note naming it."""
    full, table, summary = reference
    out = _copy(full, tmp_path / "cut")
    (out / "table.csv").unlink()
    (out / "records/000000002-000000003.jsonl").unlink()
    cut = out / "records/000000004-000000005.jsonl"
    cut.write_bytes(cut.read_bytes()[:-40])
    keep = {p.name: p.read_bytes() for p in (out / "records").glob("*.jsonl") if p != cut}
    capsys.readouterr()
    _sweep(out)
    err = capsys.readouterr().err
    assert "000000004-000000005.jsonl is damaged" in err and "its 2 samples run again" in err
    assert (out / "records/000000004-000000005.jsonl.damaged").is_file()
    assert all((out / "records" / k).read_bytes() == v for k, v in keep.items())
    assert (out / "table.csv").read_bytes() == table and (out / "summary.json").read_bytes() == summary


@pytest.mark.parametrize(("damage", "why"), [
    (lambda text: text.replace("\n", "\n{not json\n", 1), "holds 3 lines"),
    (lambda text: text.split("\n", 1)[1], "holds 1 lines"),
    (lambda text: text.replace('"index":0', '"index":7'), "line 1 is not the record of sample 0"),
])
def test_damaged_file_is_named_with_its_fault(reference, tmp_path, damage, why):
    full, table, _ = reference
    out = _copy(full, tmp_path / "d")
    p = out / "records/000000000-000000001.jsonl"
    p.write_text(damage(p.read_text()))
    notes = []
    stored = scan(out, note=notes.append)
    assert len(notes) == 1 and p.name in notes[0] and why in notes[0], notes
    assert stored.done == set(range(2, N))
    _sweep(out)
    assert (out / "table.csv").read_bytes() == table


def test_overlapping_files_refused(reference, tmp_path):
    full, _, _ = reference
    out = _copy(full, tmp_path / "o")
    lines = (out / "records/000000000-000000001.jsonl").read_text().splitlines(keepends=True)
    lines += (out / "records/000000002-000000003.jsonl").read_text().splitlines(keepends=True)[:1]
    (out / "records/000000000-000000002.jsonl").write_text("".join(lines))
    with pytest.raises(OutputError, match=r"000000000-000000001.jsonl and 000000000-000000002.jsonl both hold samples "
                                          r"0..1; remove one"):
        _sweep(out)


def test_per_sample_folder_of_an_older_sweep_migrated(reference, tmp_path, capsys):
    """A folder written before the batched format (samples/NNNNNN.json, one record each; here the first five of
    eight) resumes: its records are regrouped into records/, the per-sample files removed, the missing samples
    run, and the table equals the uninterrupted run's."""
    full, table, _ = reference
    out = tmp_path / "old"
    out.mkdir()
    (out / "sweep.json").write_bytes((full / "sweep.json").read_bytes())
    for rec in load_records(full)[:5]:
        write_json(out / "samples" / f"{rec['index']:06d}.json", rec)
    capsys.readouterr()
    _sweep(out)
    assert "moved 5 per-sample records from samples/" in capsys.readouterr().err
    assert not (out / "samples").exists()
    assert (out / "table.csv").read_bytes() == table


def test_tasks_in_flight_bounded(tmp_path, monkeypatch):
    """At most 2 tasks per worker are submitted and not yet written (what keeps a 10^5-sample sweep's memory flat):
    one worker, so at most 2 at any submit, while the sweep has 4 tasks."""
    from fjr_mujoco.sweep import store
    counts = {"submitted": 0, "written": 0, "most": 0}
    real = store.write_task

    def write_task(*a, **k):
        counts["written"] += 1
        return real(*a, **k)

    class Counting(ThreadPoolExecutor):
        def submit(self, fn, *a, **k):
            counts["submitted"] += 1
            counts["most"] = max(counts["most"], counts["submitted"] - counts["written"])
            return super().submit(fn, *a, **k)

    monkeypatch.setattr(store, "write_task", write_task)
    info = {}
    run_sweep(_cfg(), N, tmp_path, executor=Counting(1), progress=False, figures=False, batch=BATCH, info=info)
    assert counts["submitted"] == counts["written"] == N // BATCH
    assert counts["most"] == 2
    assert info["ran"] == N and info["reused"] == 0


def test_chunks_follow_gaps():
    assert chunks([0, 1, 2, 5, 6, 9], 2) == [[0, 1], [2], [5, 6], [9]]


def test_reused_model_equals_a_fresh_copy():
    """apply_changes into a reused model (the sweep's ModelPool) gives, after any earlier change, the model a fresh
    copy gives, on every array field: exact equality (the same arithmetic on the same inputs; no tolerance)."""
    robot = load_robot("single_link")
    pool = copy.deepcopy(robot.model)
    changes = [{"joint1.stiffness": 120.0, "payload.mass": 0.05, "joint1.rotor_friction": 0.1},
               {"joint1.link_mass_scale": 1.1, "joint1.motor_damping": 0.3, "joint1.torque_limit": 50.0},
               {"joint1.rotor_body_inertia": 0.4, "joint1.stiffness_cubic": 10.0, "joint1.com_x": 0.01},
               {"joint1.stiffness_quadratic": 5.0, "joint1.link_damping": 0.1, "joint1.link_friction": 0.05,
                "joint1.link_mass": 1.5, "joint1.link_inertia_scale": 0.9, "joint1.com_y": 0.01, "joint1.com_z": -0.01,
                "payload.mass": 0.2, "payload.x": 0.1, "payload.y": 0.0, "payload.z": 0.02},
               {"joint1.rotor_inertia": 0.6}]  # every model parameter of fjr_mujoco.perturb at least once
    for ch in changes:
        fresh = apply_changes(robot, ch).model
        reused = apply_changes(robot, ch, into=pool).model
        assert reused is pool
        for name in dir(fresh):
            a = getattr(fresh, name, None)
            if isinstance(a, np.ndarray):
                np.testing.assert_array_equal(getattr(reused, name), a, err_msg=f"{name} after {ch}")
        for sub in ("opt", "stat"):
            for name in dir(getattr(fresh, sub)):
                a = getattr(getattr(fresh, sub), name)
                if isinstance(a, (float, int, np.ndarray)) and not name.startswith("_"):
                    np.testing.assert_array_equal(getattr(getattr(reused, sub), name), a, err_msg=f"{sub}.{name}")
    assert mujoco.mj_stateSize(pool, mujoco.mjtState.mjSTATE_FULLPHYSICS) > 0


def test_streamed_worst_equals_the_sorted_one():
    """Summary's k-worst heap gives worst()'s order (diverged earliest first, then by error, ties by index)."""
    rng = np.random.default_rng(0)
    recs = []
    for i in range(60):
        st = ["ok", "diverged", "invalid"][int(rng.integers(3))]
        met = None if st == "invalid" else {"t_end": float(rng.choice([0.5, 1.0])), "max_abs_error": 0.1,
                                            "max_abs_error_total": float(rng.choice([0.1, 0.2, 0.3])),
                                            "peak_torque": float(i)}
        recs.append({"index": i, "status": st, "metrics": met, "error": None if met else "bad", "values": {}})
    s = Summary()
    for r in recs:
        s.add(r)
    assert [r["index"] for r in s.worst()] == [r["index"] for r in worst(recs, 5)]


def test_reference_sweep_is_the_plain_path(reference, tmp_path):
    """The batched, reused-model records equal the plain one-sample-at-a-time ones (run_sample, fresh copies)."""
    from fjr_mujoco.sweep import nominal_plan, resolve, run_sample
    full, _, _ = reference
    cfg = _cfg()
    plan = nominal_plan(cfg)
    cfg = replace(cfg, spec=resolve(cfg.spec, plan.robot, plan.gains))
    for rec in load_records(full)[:3]:
        plain = json.loads(record_line(run_sample(cfg, rec["index"])))  # as stored
        assert {k: v for k, v in plain.items() if k != "wall_time_s"} == \
            {k: v for k, v in rec.items() if k != "wall_time_s"}
