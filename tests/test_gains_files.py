"""The shipped tuned gains (examples/gains/): every file loads and validates for its own model and controller
through the reader of ``fjr run --gains-file``, and every file was made with experiments/tune_all.py's one budget
and horizon (equal effort for every pair, issue 23)."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

from fjr_mujoco.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
GAINS_DIR = ROOT / "examples" / "gains"
FILES = sorted(p for p in GAINS_DIR.glob("*.json") if p.name != "timings.json")


def _tune_all():
    """experiments/tune_all.py as a module (its settings are the shipped files' settings)."""
    sys.path.insert(0, str(ROOT / "experiments"))
    try:
        spec = importlib.util.spec_from_file_location("tune_all", ROOT / "experiments" / "tune_all.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
    finally:
        sys.path.remove(str(ROOT / "experiments"))
    return mod


def check_gains_file(path: Path, tune_all) -> dict:
    """Assert that ``path`` is a gains file of tune_all's settings for the pair its name says; returns it."""
    from fjr_mujoco.run import RunSpec
    from fjr_mujoco.tune import gains_file_spec
    rec = json.loads(path.read_text())
    model, controller = rec["model"], rec["controller"]
    assert path.name == f"{model}_{controller}.json"
    # equal budget, horizon, optimiser and window for every pair; the command in the file rebuilds it
    assert (rec["budget"], rec["seed"], rec["sampler"]) == (tune_all.BUDGET, tune_all.SEED, "tpe")
    assert rec["spec"]["duration"] == tune_all.DURATION and rec["trials"]["complete"] >= tune_all.BUDGET
    assert rec["transient"] == min(5.0, tune_all.DURATION / 4)  # fjr compare's window of a 10 s run
    assert rec["command"] == "fjr " + " ".join(tune_all.tune_argv(model, controller, GAINS_DIR))
    # it loads for its own pair through fjr run's reader, and the builder accepts its gains
    spec = gains_file_spec(RunSpec.from_options(model, controller=controller, duration=tune_all.DURATION), path)
    assert dict(spec.gain) == rec["gains"]
    return rec


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_shipped_gains_file_loads_and_validates_for_its_pair(path):
    check_gains_file(path, _tune_all())


def test_the_check_refuses_a_file_of_another_budget_or_pair(tmp_path):
    tune_all = _tune_all()
    path = FILES[0]
    rec = json.loads(path.read_text())
    unequal = tmp_path / path.name
    unequal.write_text(json.dumps(rec | {"budget": tune_all.BUDGET + 20}))
    with pytest.raises(AssertionError):
        check_gains_file(unequal, tune_all)
    short = tmp_path / path.name
    short.write_text(json.dumps(rec | {"spec": rec["spec"] | {"duration": 3.0}}))
    with pytest.raises(AssertionError):
        check_gains_file(short, tune_all)
    # the file read for another model is refused by fjr run's reader, naming the file
    from fjr_mujoco.run import RunSpec
    from fjr_mujoco.tune import gains_file_spec
    other = "two_link_paper" if rec["model"] != "two_link_paper" else "single_link"
    with pytest.raises(ConfigError, match=f"tuned for model '{rec['model']}', not '{other}'"):
        gains_file_spec(RunSpec.from_options(other, controller=rec["controller"]), path)


def test_every_shipped_pair_has_a_file_or_a_stated_refusal():
    """Issue 23: every shipped model x controller is tuned, or the builder refuses it at the model's defaults and
    docs/results/tune_all.md lists it with the reason, or that page (written by the script from the files present)
    lists it as not tuned yet: no pair goes missing unsaid."""
    from fjr_mujoco.robot import available_models
    from fjr_mujoco.run import CONTROLLERS
    tune_all = _tune_all()
    have = {p.stem for p in FILES}
    page = (ROOT / "docs" / "results" / "tune_all.md").read_text()
    missing = []
    for model in available_models():
        for controller in CONTROLLERS:
            if f"{model}_{controller}" in have:
                continue
            why = tune_all.refusal(model, controller)
            if why is not None:
                said = f"- {model} / {controller}: `{why}`" in page
            else:
                said = any(line.startswith("Not tuned yet") and f"{model} / {controller}" in line
                           for line in page.splitlines())
            if not said:
                missing.append(f"{model}/{controller}")
    assert not missing, f"no gains file and no stated refusal: {missing} (run experiments/tune_all.py)"
