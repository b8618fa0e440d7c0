"""The DSC rule's two knobs chosen for the rate AND the rating, by simulating the nominal model (issue 22).

The gain rule (:func:`fjr_mujoco.tuning.suggest`) derives every DSC gain from one link bandwidth, which it takes
from the control period: the fastest the sampled rotor stage resolves. It does not see the torque rating, nor
the lightly damped modes that a high bandwidth excites on some arms (three_link at 60 rad/s: a 1.7 Hz
oscillation with no saturated period; at the rule's 89 rad/s: 23 % of the periods saturated), and it is
conservative where the rotors differ. Which bandwidth is
best depends on the arm (measured at 1 kHz, rated, 4 s: three_link best near 20 rad/s, two_link_planar at the
rule's 222 rad/s), and so does the deflection estimate's rate (two_link_planar 2.8e-3 rad at 10 rad/s against
5.7e-3 at the default 3 rad/s; panda_flex saturates at 10 rad/s).

This module chooses them the way a practitioner does, on the NOMINAL model, at the run's own control rate,
rating, reference and initial state: a deterministic coordinate search,

1. link bandwidth on the ladder w_k = w_rate ratio^k, k = 0, 1, ... upward, then k = -1, -2, ... downward, at
   the spec's bias rate, each way stopping two rungs after the best so far or at ``max_rungs``; both ways,
   because the objective is not unimodal (three_link, 10 s: 0.53 rad at w_rate = 89 rad/s, 2.7e-3 at 300,
   0.46 at 450 saturated; 1.8e-3 at 26). w_rate is the rule's bandwidth for the control period; it is
   conservative where the rotors differ (the rule sizes the rotor stage for the lightest one: the flexified UR5
   at 500 Hz gets 12 rad/s and 0.49 rad, 40 rad/s gives 0.011 rad), and the simulation, not the rule, says
   whether more is stable on the nominal model (it says nothing of the margin under a perturbed one);
2. bias rate among ``bias_rates`` at that bandwidth;

each candidate one simulation of ``horizon`` seconds (10 s by default, whatever the run's duration) scored by
fjr tune's objective
(:data:`fjr_mujoco.tune.OBJECTIVE`: max |z1| after the transient, divergence and saturation penalised). The
winner is a plain :class:`~fjr_mujoco.run.RunSpec` with numbers in ``link_bandwidth`` and ``bias_rate``;
:func:`~fjr_mujoco.run.plan_run` itself never simulates. What the search reads of the model: all of it, through
MuJoCo (M, C, h, K, B, friction, the rating), at design time; the law at run time reads what it read before.
Every output that uses it says so (:attr:`SearchResult.reads`), and it is a tuning budget of
``evaluations`` simulations, stated beside any comparison. Results are cached by the spec, the model's
compiled contents and this module's settings (``FJR_CACHE_DIR``/rule_search), so a second run costs nothing.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, replace

import mujoco

from fjr_mujoco.errors import ConfigError, GainError, SimulationError
from fjr_mujoco.memo import model_digest

SEARCH_VERSION = 3  # bump when the search's rule changes: cached results of an older rule are not reused
DEFAULT_HORIZON = 10.0  # [s] whatever the run's duration: the knobs of a model and task do not change with how long
# one runs it, and a short horizon picks others (two_link_planar, 4 s: 148 rad/s and kappa_b 3, 8.1e-3 rad median
# under moderate uncertainty; 10 s: 222 rad/s and 10); the issue-23 lesson: 3 s is too short
DEFAULT_RATIO = 1.5
DEFAULT_MAX_RUNGS = 9  # w_rate 1.5^{+-8} = w_rate x 26 or / 26
DEFAULT_BIAS_RATES = (1.0, 3.0, 10.0)  # [rad/s] the deflection estimate's pole kappa_b (run.DEFAULT_BIAS_RATE = 3)
READS = ("the nominal model, simulated through MuJoCo (M, C, h, K, B, friction, the torque rating) at design "
         "time: a nominal-model search of the rule's link bandwidth and bias rate")


@dataclass(frozen=True)
class Candidate:
    link_bandwidth: float  # [rad/s]
    bias_rate: float  # [rad/s]
    score: float  # fjr tune's objective [rad]
    max_abs_error: float | None  # [rad]; None when undefined (a diverged run: no window)
    saturation: float | None
    reason: str


@dataclass(frozen=True)
class SearchResult:
    """What :func:`search` chose: ``spec`` (the input with the winning numbers), the candidates in the order
    they were simulated, the horizon [s], the rule's own bandwidth for the rate [rad/s], and whether the result
    came from the cache."""

    spec: object
    candidates: tuple[Candidate, ...]
    horizon: float
    rate_bandwidth: float
    cached: bool = False
    reads: str = READS

    @property
    def best(self) -> Candidate:
        return min(self.candidates, key=lambda c: c.score)

    @property
    def evaluations(self) -> int:
        return len(self.candidates)

    def summary(self) -> str:
        b = self.best
        err = "-" if b.max_abs_error is None else f"{b.max_abs_error:.3g} rad"
        return (f"link bandwidth {b.link_bandwidth:.4g} rad/s and bias rate {b.bias_rate:g} rad/s chosen by a "
                f"nominal-model search ({self.evaluations} simulations of {self.horizon:g} s"
                f"{', cached' if self.cached else ''}; the rule's bandwidth for the rate: "
                f"{self.rate_bandwidth:.4g} rad/s; nominal max |z1| {err}); the search reads {self.reads}")

    def as_dict(self) -> dict:
        return {"link_bandwidth": self.best.link_bandwidth, "bias_rate": self.best.bias_rate,
                "horizon": self.horizon, "rate_bandwidth": self.rate_bandwidth, "evaluations": self.evaluations,
                "cached": self.cached, "reads": self.reads, "candidates": [asdict(c) for c in self.candidates]}


def _key(spec, robot, horizon, ratio, max_rungs, bias_rates) -> str:
    from fjr_mujoco import __version__
    s = spec.flat()
    s.pop("duration")  # the horizon is in the key instead
    ident = {"spec": s, "model": model_digest(robot.model), "horizon": horizon, "ratio": ratio,
             "max_rungs": max_rungs, "bias_rates": list(bias_rates), "version": SEARCH_VERSION,
             "fjr_mujoco": __version__, "mujoco": mujoco.__version__}
    return hashlib.sha256(json.dumps(ident, sort_keys=True, default=str).encode()).hexdigest()[:24]


def _cache_file(key: str):
    from fjr_mujoco.compiled.codegen import cache_dir
    return cache_dir() / "rule_search" / f"{key}.json"


def _load(path, spec, horizon, rate_bw) -> SearchResult | None:
    try:
        d = json.loads(path.read_text())
        cands = tuple(Candidate(**c) for c in d["candidates"])
    except (OSError, ValueError, KeyError, TypeError):
        return None  # absent or damaged: searched again (and rewritten)
    best = min(cands, key=lambda c: c.score)
    return SearchResult(spec.with_options(link_bandwidth=best.link_bandwidth, bias_rate=best.bias_rate), cands,
                        horizon, rate_bw, cached=True)


def _store(path, result: SearchResult) -> None:
    from fjr_mujoco.atomic import write_text
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_text(path, json.dumps(result.as_dict(), indent=1))
    except OSError:
        pass  # an unwritable cache costs the next run a search, nothing else


def evaluate(spec, link_bandwidth: float, bias_rate: float, horizon: float) -> Candidate:
    """One candidate: ``spec`` at these two knobs, simulated for ``horizon`` s on the nominal model, scored."""
    from fjr_mujoco.run import build_run, plan_run
    from fjr_mujoco.tune import REFUSED_SCORE, score_result
    try:
        plan = plan_run(spec.with_options(duration=horizon, link_bandwidth=float(link_bandwidth),
                                         bias_rate=float(bias_rate)))
        r = build_run(plan).simulate()
    except (GainError, ConfigError, SimulationError) as exc:
        return Candidate(float(link_bandwidth), float(bias_rate), REFUSED_SCORE, None, None,
                         f"refused: {str(exc).splitlines()[0]}")
    sc = score_result(r, transient=plan.transient, duration=horizon)
    sat = None if sc.saturation is None or not math.isfinite(float(sc.saturation)) else float(sc.saturation)
    err = sc.max_abs_error if sc.max_abs_error is not None and math.isfinite(sc.max_abs_error) else None
    return Candidate(float(link_bandwidth), float(bias_rate), float(sc.value), err, sat, sc.reason)


def search(spec, *, horizon: float | None = None, ratio: float = DEFAULT_RATIO,
           max_rungs: int = DEFAULT_MAX_RUNGS, bias_rates: tuple[float, ...] = DEFAULT_BIAS_RATES,
           use_cache: bool = True, progress=None) -> SearchResult:
    """The search of the module docstring for a DSC-family ``spec`` whose law is a derived variant (the rule's
    bandwidth exists only there), or a backstepping one with its rule's variant (tuning.suggest_backstepping: the
    same two knobs, docs/theory/derivations.md, "Real-drive elements for backstepping"). ``progress(candidate)`` is
    called after each simulation."""
    from fjr_mujoco.run import plan_run
    spec = spec.with_options(knobs="rule")  # the search starts from the rule, never from a shipped choice
    fam = spec.backstepping if spec.controller == "backstepping" else spec.dsc
    if fam.first.link_bandwidth is not None:
        raise ConfigError("rule search: the spec already fixes link_bandwidth "
                          f"({fam.first.link_bandwidth:g} rad/s); the search chooses it")
    if not (ratio > 1 and math.isfinite(ratio)) or max_rungs < 1 or not bias_rates:
        raise ConfigError(f"rule search: ratio must be > 1, max_rungs >= 1 and bias_rates non-empty, got "
                          f"{ratio!r}, {max_rungs!r}, {bias_rates!r}")
    horizon = float(DEFAULT_HORIZON if horizon is None else horizon)
    base = plan_run(replace(spec, duration=horizon))
    sug = base.suggestion
    options = base.bs_options if spec.controller == "backstepping" else base.dsc_options
    if options is None or sug is None or not hasattr(sug, "bandwidth"):
        raise ConfigError(f"rule search: controller '{spec.controller}' with this spec has no link bandwidth to "
                          "choose (it applies to the DSC controllers' derived laws: the arms' default, or "
                          "--dsc-law feedforward_scaled)")
    rate_bw = float(sug.bandwidth)
    path = _cache_file(_key(spec, base.robot, horizon, ratio, max_rungs, bias_rates))
    if use_cache:
        hit = _load(path, spec, horizon, rate_bw)
        if hit is not None:
            return hit
    cands: list[Candidate] = []

    def run(bw, br):
        c = evaluate(spec, bw, br, horizon)
        cands.append(c)
        if progress is not None:
            progress(c)
        return c

    best = run(rate_bw, fam.kappa_b)
    for direction in (ratio, 1 / ratio):  # both ways: the objective is not unimodal in the bandwidth (three_link)
        since = 0
        for k in range(1, max_rungs):
            c = run(rate_bw * direction**k, fam.kappa_b)
            if c.score < best.score:
                best, since = c, 0
            else:
                since += 1
                if since >= 2:
                    break
    for br in bias_rates if options.adapts_bias else ():  # no deflection estimate: no bias rate to choose
        if br != fam.kappa_b:
            c = run(best.link_bandwidth, br)
            if c.score < best.score:
                best = c
    out = SearchResult(spec.with_options(link_bandwidth=best.link_bandwidth, bias_rate=best.bias_rate), tuple(cands),
                       horizon, rate_bw)
    if use_cache:
        _store(path, out)
    return out


# ---- shipped searches: the default knobs of the shipped arms (fjr_mujoco/designs.py reads them) -------------------


def ship_record(result: SearchResult, spec, robot, command: str) -> dict:
    """The JSON record of ``result`` (a :func:`search`) for ``examples/designs/`` (:mod:`fjr_mujoco.designs`)."""
    from fjr_mujoco.designs import ship_ident, ship_key
    ident = ship_ident(spec, robot)
    best = result.best
    return {"key": ship_key(ident), "what": "the DSC rule's link bandwidth and bias rate chosen by simulating the "
            "nominal model (fjr_mujoco/rule_search.py); the default knobs of this model and run (knobs 'auto')",
            "command": command, "chosen": {"link_bandwidth": best.link_bandwidth, "bias_rate": best.bias_rate,
                                           "score": best.score, "max_abs_error": best.max_abs_error,
                                           "saturation": best.saturation},
            "rate_bandwidth": result.rate_bandwidth, "horizon": result.horizon, "evaluations": result.evaluations,
            "reads": result.reads, "search": {"ratio": DEFAULT_RATIO, "max_rungs": DEFAULT_MAX_RUNGS,
                                              "bias_rates": list(DEFAULT_BIAS_RATES), "version": SEARCH_VERSION},
            "ident": ident, "candidates": [asdict(c) for c in result.candidates]}
