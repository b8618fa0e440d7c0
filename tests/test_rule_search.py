"""The DSC rule's knobs chosen on the nominal model (fjr_mujoco/rule_search.py; issue 22, the rule for the rating).

On the single link with the arms' derived law (feedforward_scaled, the only laws with a link bandwidth), 1 s
horizons at dt = 1 ms: seconds in all. The claims: the winner is the best candidate simulated and its score is
the objective of that spec re-simulated (bit for bit: the same deterministic run); the ladder starts at the
rule's bandwidth for the rate, on powers of 1.5, going up first and then down; the search is reproducible and
its cache returns the same choice; bad input is refused with the reason.
"""

from __future__ import annotations

import json
import math

import pytest

from fjr_mujoco import rule_search
from fjr_mujoco.errors import ConfigError
from fjr_mujoco.rule_search import evaluate, search
from fjr_mujoco.run import RunSpec

SPEC = RunSpec.from_options(model="single_link", dsc_law="feedforward_scaled", duration=1.0)
SETTINGS = dict(max_rungs=3, bias_rates=(3.0, 10.0), horizon=1.0)  # 1 s: seconds (the default is 10 s)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """The search's cache in a test folder (the compile cache stays the suite's own)."""
    monkeypatch.setattr(rule_search, "_cache_file", lambda key: tmp_path / f"{key}.json")
    return tmp_path


def test_search_picks_the_best_candidate_and_its_score_is_the_objective(cache):
    res = search(SPEC, **SETTINGS)
    best = res.best
    assert best.score == min(c.score for c in res.candidates)
    assert res.spec.dsc.first.link_bandwidth == best.link_bandwidth and res.spec.dsc.bias_rate == best.bias_rate
    assert res.candidates[0].link_bandwidth == res.rate_bandwidth  # the ladder starts at the rule's own
    ladder = [c.link_bandwidth / res.rate_bandwidth for c in res.candidates]
    assert all(abs(math.log(x) / math.log(1.5) - round(math.log(x) / math.log(1.5))) < 1e-9 for x in ladder)
    assert ladder[1] == pytest.approx(1.5, rel=1e-12)  # up first
    assert min(ladder) < 1  # then down, whatever the way up found
    # re-simulated from the chosen spec: the same run, so the same objective to the last bit
    again = evaluate(SPEC, best.link_bandwidth, best.bias_rate, res.horizon)
    assert again.score == best.score
    # a candidate the search rejected is really worse when simulated again
    worst = max(res.candidates, key=lambda c: c.score)
    assert evaluate(SPEC, worst.link_bandwidth, worst.bias_rate, res.horizon).score > best.score or \
        worst.score == best.score


def test_search_is_reproducible_and_cached(cache):
    first = search(SPEC, **SETTINGS)
    assert not first.cached and len(list(cache.glob("*.json"))) == 1
    fresh = search(SPEC, use_cache=False, **SETTINGS)
    assert fresh.candidates == first.candidates
    hit = search(SPEC, **SETTINGS)
    assert hit.cached and hit.candidates == first.candidates and hit.spec == first.spec
    (f,) = cache.glob("*.json")
    f.write_text("{ damaged")  # a damaged cache entry is searched again and rewritten
    redo = search(SPEC, **SETTINGS)
    assert not redo.cached and redo.candidates == first.candidates
    assert json.loads(f.read_text())["link_bandwidth"] == first.best.link_bandwidth
    other = search(SPEC, max_rungs=2, bias_rates=(3.0,), horizon=1.0)  # other settings: another key
    assert not other.cached


def test_search_refuses_what_it_cannot_choose(cache):
    with pytest.raises(ConfigError, match="already fixes link_bandwidth"):
        search(RunSpec.from_options(model="single_link", dsc_law="feedforward_scaled", link_bandwidth=20.0))
    with pytest.raises(ConfigError, match="no link bandwidth to choose"):
        search(RunSpec.from_options(model="single_link", controller="pd_gravity", duration=1.0))
    with pytest.raises(ConfigError, match="ratio must be > 1"):
        search(SPEC, ratio=1.0)
