"""The shipped nominal-model searches (examples/designs/, tools/ship_designs.py): the default knobs of the shipped
arms (``RunSpec.dsc.knobs = "auto"``). What is checked: each record is the search of its model's current default
run (its key), ``plan_run`` takes its knobs exactly when the key matches and says so in the notes and the model
knowledge, the record is internally consistent (its choice is its best candidate), and re-simulating the chosen
candidate gives the recorded score (the record is a measurement of this code and model, not a number typed in)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fjr_mujoco.designs import DESIGNS, ship_ident, ship_key, shipped_choice
from fjr_mujoco.errors import ConfigError
from fjr_mujoco.robot import load_robot
from fjr_mujoco.rule_search import evaluate
from fjr_mujoco.run import ReferenceSpec, RunSpec, plan_run

FOLDER = Path(__file__).resolve().parents[1] / "examples" / DESIGNS
MODELS = ("panda_flex", "two_link_planar", "two_link_paper", "three_link")


def _record(model: str) -> dict:
    return json.loads((FOLDER / f"{model}.json").read_text())


@pytest.mark.parametrize("model", MODELS)
def test_record_is_the_search_of_the_current_default_run(model):
    rec = _record(model)
    assert rec["key"] == ship_key(ship_ident(RunSpec(model=model), load_robot(model))), (
        f"examples/designs/{model}.json is stale: regenerate with tools/ship_designs.py write {model}")
    best = min(rec["candidates"], key=lambda c: c["score"])
    assert (best["link_bandwidth"], best["bias_rate"]) == (rec["chosen"]["link_bandwidth"],
                                                         rec["chosen"]["bias_rate"])
    assert rec["evaluations"] == len(rec["candidates"])


def test_auto_takes_the_shipped_knobs_and_says_so():
    rec = _record("three_link")
    plan = plan_run(RunSpec(model="three_link", duration=1.0))
    bw = plan.suggestion.bandwidth
    assert bw == pytest.approx(rec["chosen"]["link_bandwidth"], rel=1e-12)  # the same number, through the rule
    assert plan.spec.dsc.kappa_b == rec["chosen"]["bias_rate"]
    assert plan.knob_search["file"] == "examples/designs/three_link.json"
    assert any("examples/designs/three_link.json" in n for n in plan.notes)
    from fjr_mujoco.run import build_run
    run = build_run(plan)
    assert "knobs: the nominal model, simulated through MuJoCo" in plan.model_knowledge(run.controller)
    # how the loop is run does not change the task: the compiled backend takes the same record
    assert shipped_choice(RunSpec.from_options("three_link", backend="compiled"), load_robot("three_link"))
    # the frozen-theta-hat ablation runs at the adaptive law's knobs
    nonad = plan_run(RunSpec(model="three_link", controller="dsc_nonadaptive", duration=1.0))
    assert nonad.suggestion.bandwidth == bw
    # knobs "rule": the rule's own bandwidth for the control period, which differs here (the record says which)
    rule = plan_run(RunSpec.from_options("three_link", duration=1.0, knobs="rule"))
    assert rule.knob_search is None
    assert rule.suggestion.bandwidth == pytest.approx(rec["rate_bandwidth"], rel=1e-12)
    assert rule.suggestion.bandwidth != pytest.approx(bw, rel=1e-3)


def test_another_run_falls_back_to_the_rule():
    """A run the record is not the search of (another control rate; another reference) gets the rule, said in a
    note: a shipped choice is never applied to a task it was not searched for."""
    for spec in (RunSpec.from_options("three_link", duration=1.0, control_rate=500.0),
                 RunSpec.from_options("three_link", duration=1.0, reference=ReferenceSpec(amplitude=0.3))):
        assert shipped_choice(spec, load_robot("three_link")) is None
        plan = plan_run(spec)
        assert plan.knob_search is None
        assert any("no nominal-model search is shipped" in n for n in plan.notes)
    # a given bandwidth or bias rate wins over the record
    plan = plan_run(RunSpec.from_options("three_link", duration=1.0, link_bandwidth=50.0))
    assert plan.knob_search is None and plan.suggestion.bandwidth == 50.0


def test_damaged_record_is_refused_naming_its_file(tmp_path, monkeypatch):
    (tmp_path / DESIGNS).mkdir()
    (tmp_path / DESIGNS / "broken.json").write_text('{"key": ')
    import fjr_mujoco.resources as resources
    monkeypatch.setattr(resources, "shipped", lambda kind: tmp_path)
    with pytest.raises(ConfigError, match="broken.json"):  # asked directly: plan_run is memoised per process
        shipped_choice(RunSpec(model="three_link"), load_robot("three_link"))


def test_chosen_candidate_resimulates_to_its_recorded_score():
    """two_link_planar's chosen knobs, simulated again for the record's horizon on the nominal model: the same
    objective. Tolerance rel 1e-6: the objective is the max |z1| of a run that tracks (plus the saturated
    fraction, a count), which rounding on another CPU (FMA or not) moves far less than that; a changed law,
    model or default moves it at the percent level (the candidates of the record differ by 10-100 %)."""
    rec = _record("two_link_planar")
    c = rec["chosen"]
    got = evaluate(RunSpec(model="two_link_planar").with_options(knobs="rule"), c["link_bandwidth"],
                   c["bias_rate"], rec["horizon"])
    assert got.score == pytest.approx(c["score"], rel=1e-6)
    other = min((x for x in rec["candidates"] if x["link_bandwidth"] != c["link_bandwidth"]),
                key=lambda x: x["score"])
    assert other["score"] > c["score"] * (1 + 1e-3)  # the candidates are told apart far beyond that tolerance
