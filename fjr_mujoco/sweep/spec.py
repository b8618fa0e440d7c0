"""Perturbation specs of a study: parse and check the TOML, draw reproducible samples.

A spec (TOML) names parameters and how to draw them::

    description = "moderate uncertainty"
    [parameters]
    joint1.stiffness = {dist = "uniform_rel", range = 0.2}     # nominal (the model's K) * (1 +- 0.2)
    joint1.link_mass_scale = 0.5                              # a fixed value
    joint1.f1_cos = {dist = "normal", mean = -0.5, std = 0.1}  # disturbance f1 = a cos q1
    gain.c1 = {dist = "choice", values = [1, 2, 4]}            # a gain study (Remark 4)
    nonideal.noise_q1 = 1e-4                                   # sensor noise std [rad]

Names (dotted TOML keys or quoted strings, nested tables are flattened):

- ``<joint>.<p>`` and ``payload.<p>``: model and disturbance parameters of :mod:`fjr_mujoco.perturb`;
- ``gain.<g>``: a field of :class:`~fjr_mujoco.controllers.DSCGains`;
- ``nonideal.<f>``: a field of :class:`~fjr_mujoco.controllers.nonideal.NonIdeal` (noise, quantisation, delay,
  torque limit, control_every).

- ``*.<p>`` (TOML: ``[parameters."*"]`` or ``"*".p = ...``): ``<joint>.<p>`` for EVERY flexible joint of the model,
  each drawn independently (expanded by :func:`resolve`; a name given for one joint as well wins there), so one
  spec applies to models with any number of joints.

Distributions: a number (fixed), ``{dist="fixed", value=v}``, ``{dist="uniform_rel", range=r}``
(nominal (1 +- r)), ``{dist="uniform", low=a, high=b}``, ``{dist="normal", mean=m, std=s}``,
``{dist="normal_rel", std=s}`` (nominal (1 + s N(0,1))), ``{dist="choice", values=[...]}``. ``nominal=...`` may be
given to the relative ones; otherwise it is the model's value (perturb.nominal_value), the gain's default or the
ideal non-ideality. ``of = "<p>"`` (``uniform`` and ``normal`` only, model parameters only) scales the draw by the
nominal of the model parameter ``<p>`` of the same joint (``payload.*``: of the last joint), so a value is relative
to a model quantity other than its own: ``"*".stiffness_cubic = {dist = "uniform", low = 0, high = 100,
of = "stiffness"}`` draws k3 in [0, 100 K] N m/rad^3, ``payload.mass = {dist = "uniform", low = 0, high = 0.5,
of = "link_mass"}`` up to half the last link's mass. Where that nominal is not finite (``of = "torque_limit"`` on
a motor without a rating) the parameter is fixed at 0 on that joint (the resolved spec, stored with a study, says
so). :func:`resolve` turns ``of`` into plain numbers (``scaled_by`` in the resolved spec says by what).

Reproducibility: sample ``index`` of a sweep with seed ``seed`` draws its parameters, in sorted name order, from
``np.random.default_rng([seed, index])``, and its sensor noise from ``np.random.default_rng([seed, index, 1])``;
nothing else is random. The sampled values are stored with the results.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np

from fjr_mujoco.errors import ConfigError

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

DISTRIBUTIONS: dict[str, tuple[set[str], set[str]]] = {  # kind -> (required keys, optional keys)
    "fixed": ({"value"}, set()),
    "uniform_rel": ({"range"}, {"nominal"}),
    "uniform": ({"low", "high"}, {"of"}),
    "normal": ({"mean", "std"}, {"of"}),
    "normal_rel": ({"std"}, {"nominal"}),
    "choice": ({"values"}, set()),
}
NAMESPACES = ("<joint>", "*", "payload", "gain", "nonideal")
EVERY_JOINT = "*"  # ``*.<p>``: the parameter on every flexible joint


@dataclass(frozen=True)
class Dist:
    """One parameter's distribution (``args``: the keys of the TOML table other than ``dist``)."""

    kind: str
    args: dict

    def sample(self, rng: np.random.Generator) -> float:
        a = self.args
        if self.kind == "fixed":
            return float(a["value"])
        if self.kind == "uniform_rel":
            return float(a["nominal"] * (1.0 + rng.uniform(-a["range"], a["range"])))
        if self.kind == "uniform":
            return float(rng.uniform(a["low"], a["high"]))
        if self.kind == "normal":
            return float(a["mean"] + a["std"] * rng.standard_normal())
        if self.kind == "normal_rel":
            return float(a["nominal"] * (1.0 + a["std"] * rng.standard_normal()))
        return float(a["values"][int(rng.integers(len(a["values"])))])

    @property
    def varies(self) -> bool:
        a = self.args
        return not (self.kind == "fixed" or (self.kind in ("uniform_rel",) and a["range"] == 0)
                    or (self.kind in ("normal", "normal_rel") and a["std"] == 0)
                    or (self.kind == "choice" and len(set(a["values"])) == 1))


@dataclass(frozen=True)
class Spec:
    parameters: dict[str, Dist]
    description: str = ""
    source: str = "<spec>"


def _number(where: str, key: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{where}: '{key}' must be a number, got {v!r}")
    if not math.isfinite(v):
        raise ConfigError(f"{where}: '{key}' must be finite, got {v!r}")
    return float(v)


def _parse_dist(where: str, raw) -> Dist:
    if not isinstance(raw, dict):
        return Dist("fixed", {"value": _number(where, "value", raw)})
    kind = raw.get("dist")
    if kind not in DISTRIBUTIONS:
        raise ConfigError(f"{where}: unknown distribution {kind!r}; choose one of {', '.join(DISTRIBUTIONS)}")
    req, opt = DISTRIBUTIONS[kind]
    keys = set(raw) - {"dist"}
    if req - keys:
        raise ConfigError(f"{where}: distribution '{kind}' needs {', '.join(sorted(req - keys))}")
    if keys - req - opt:
        raise ConfigError(f"{where}: distribution '{kind}' does not take {', '.join(sorted(keys - req - opt))}; "
                          f"it takes {', '.join(sorted(req | opt))}")
    args: dict = {}
    for k in sorted(keys):
        if k == "of":
            if not isinstance(raw[k], str):
                raise ConfigError(f"{where}: 'of' must name a model parameter (e.g. \"stiffness\"), got {raw[k]!r}")
            args[k] = raw[k]
        elif k == "values":
            vals = raw[k]
            if not isinstance(vals, list) or not vals:
                raise ConfigError(f"{where}: 'values' must be a non-empty list, got {vals!r}")
            args[k] = [_number(where, "values", v) for v in vals]
        else:
            args[k] = _number(where, k, raw[k])
    for k in ("range", "std"):
        if k in args and args[k] < 0:
            raise ConfigError(f"{where}: '{k}' must be >= 0, got {args[k]}")
    if kind == "uniform" and not args["low"] <= args["high"]:
        raise ConfigError(f"{where}: needs low <= high, got low={args['low']}, high={args['high']}")
    return Dist(kind, args)


def _flatten(tbl: Mapping, prefix: str = "") -> dict:
    out = {}
    for k, v in tbl.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict) and "dist" not in v:
            out.update(_flatten(v, name + "."))
        else:
            out[name] = v
    return out


def parse_spec(data: Mapping, source: str = "<spec>") -> Spec:
    """A :class:`Spec` from a TOML document (already parsed); checks the distributions, not the names."""
    extra = set(data) - {"description", "parameters"}
    if extra:
        raise ConfigError(f"{source}: unknown top-level key(s) {', '.join(sorted(extra))}; a spec has "
                          f"'description' and a [parameters] table")
    params = _flatten(data.get("parameters", {}))
    return Spec({name: _parse_dist(f"{source}: parameter '{name}'", raw) for name, raw in sorted(params.items())},
                str(data.get("description", "")), source)


def load_spec(path: str | os.PathLike[str]) -> Spec:
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"spec file {p} not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return parse_spec(data, str(p))


def resolve(spec: Spec, robot, gains=None, controller: str = "dsc") -> Spec:
    """Check every name against ``robot``/gains/non-idealities and fill in the nominal of relative distributions.

    ``gains``: the controller's nominal gains (a dataclass instance; default the paper's DSCGains): the nominal of
    a relative ``gain.<g>`` distribution and the list of valid gain names.
    """
    from fjr_mujoco.controllers import DSCGains
    from fjr_mujoco.controllers.nonideal import NonIdeal
    from fjr_mujoco.perturb import nominal_value, split_name

    gains = {f.name: getattr(gains if gains is not None else DSCGains(), f.name)
             for f in fields(gains if gains is not None else DSCGains)}
    nonideal = {f.name: f.default for f in fields(NonIdeal)}
    params: dict[str, Dist] = {}
    for name, d in spec.parameters.items():  # "*.<p>" on every joint; a joint's own entry wins
        joint, _, p = name.partition(".")
        if joint == EVERY_JOINT:
            for j in robot.joint_names:
                if f"{j}.{p}" not in spec.parameters:
                    params[f"{j}.{p}"] = d
        else:
            params[name] = d
    out = {}
    for name, d in sorted(params.items()):
        ns, _, key = name.partition(".")
        if "of" in d.args:
            d = _scaled(spec.source, robot, name, d)
        if ns == "gain":
            if key not in gains:
                raise ConfigError(f"{spec.source}: parameter '{name}': unknown gain '{key}'; gains of {controller}: "
                                  f"{', '.join(gains)}")
            nominal = float(gains[key])
        elif ns == "nonideal":
            if key not in nonideal:
                raise ConfigError(f"{spec.source}: parameter '{name}': unknown non-ideality '{key}'; choose one "
                                  f"of {', '.join(nonideal)}")
            nominal = float(nonideal[key])
        else:
            try:
                split_name(robot, name)
            except ConfigError as exc:
                raise ConfigError(f"{spec.source}: {exc}") from None
            nominal = nominal_value(robot, name)
        if d.kind in ("uniform_rel", "normal_rel") and "nominal" not in d.args:
            d = Dist(d.kind, {**d.args, "nominal": nominal})
        out[name] = d
    return replace(spec, parameters=out)


def _scaled(source: str, robot, name: str, d: Dist) -> Dist:
    """``d`` with its ``of`` scaling applied (see the module docstring): plain numbers, or fixed 0 where the
    referenced nominal is not finite."""
    from fjr_mujoco.perturb import PARAMETERS, is_model_parameter, nominal_value
    of = d.args["of"]
    if not is_model_parameter(name) or name.startswith(("gain.", "nonideal.")):
        raise ConfigError(f"{source}: parameter '{name}': 'of' applies to model parameters only")
    if of not in PARAMETERS:
        raise ConfigError(f"{source}: parameter '{name}': 'of' = '{of}' is not a model parameter; choose one of "
                          f"{', '.join(PARAMETERS)}")
    joint = name.partition(".")[0] if not name.startswith("payload.") else robot.joint_names[-1]
    scale = nominal_value(robot, f"{joint}.{of}")
    if not math.isfinite(scale):
        return Dist("fixed", {"value": 0.0, "scaled_by": f"{joint}.{of} = {scale}: not finite, fixed at 0"})
    keys = ("low", "high") if d.kind == "uniform" else ("mean", "std")
    args = {k: v * scale if k in keys else v for k, v in d.args.items() if k != "of"}
    return Dist(d.kind, {**args, "scaled_by": f"{joint}.{of} = {scale!r}"})


def sample(spec: Spec, seed: int, index: int) -> dict[str, float]:
    """The parameter values of sample ``index``: drawn in sorted name order from default_rng([seed, index])."""
    rng = np.random.default_rng([int(seed), int(index)])
    return {name: spec.parameters[name].sample(rng) for name in sorted(spec.parameters)}
