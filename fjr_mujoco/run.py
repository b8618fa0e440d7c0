"""One way to build a closed-loop run: a typed description (:class:`RunSpec`) and the functions that build it.

``fjr run``, ``fjr sweep``, ``fjr compare``, the experiment scripts and the benchmarks all describe a run as a
:class:`RunSpec` and build it here; the command line parses into a ``RunSpec`` and stops there.

Two stages, so that a study designs once and perturbs many times:

``plan_run(spec) -> RunPlan``
    everything decided on the NOMINAL model: the robot (paper case applied, at the run's time step), the
    bounding functions (the paper's, or designed from Pinocchio's M, C, h: :mod:`fjr_mujoco.design`), the
    controller's gains before overrides (the paper's, or a rule scaled to the model), the time step, the
    reference (about the model's ``home`` keyframe when it has one), the initial-state mode, the metrics
    window, the record thinning, and a note for every decision that a user did not spell out. Cached per
    process (``RunSpec`` is hashable), so a sweep designs the nominal bounds once per worker.
``build_run(plan, *, plant=None, ...) -> Run``
    the controller (built from the nominal design: it never sees the perturbed plant) and the plant to
    simulate (``plant``: a perturbed copy of the nominal robot, at the plan's time step).

A ``RunSpec`` is made of typed parts, each validated in its own ``__post_init__``: :class:`LoopSpec` (physics step,
control rate, record, backend), :class:`DriveSpec` (torque limit, actuator delay), :class:`ReferenceSpec`, and the
controller families' options :class:`DSCSpec` and :class:`BacksteppingSpec`, which share one definition of the
first virtual control (:class:`FirstControlSpec`). The command line's flat option names (:data:`RUN_OPTIONS`) map
onto the parts in one place: :meth:`RunSpec.from_options` / :meth:`RunSpec.with_options`.

Controllers are looked up in :data:`CONTROLLERS` (name -> :class:`ControllerEntry`); an entry owns its planning
(``plan``: its law, its gain rule and the time step that rule needs, on a :class:`Planning`), says how to get its
default gains from a plan and how to build the controller.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from functools import lru_cache, partial

import numpy as np

from fjr_mujoco.errors import ConfigError
from fjr_mujoco.tuning import ARM_LAW

DEFAULT_TRANSIENT = 5.0  # [s] metrics window start of runs longer than 4 * DEFAULT_TRANSIENT
GAIN_CHOICES = ("printed", "suggested")
CASE_BOUNDS = ("printed", "assumption3")  # with --case: the paper's printed phi, or phi satisfying Assumption 3
MODEL_BOUNDS = ("design", "paper")  # without --case: designed from the model, or the paper's single-link phi
#: The DSC variants' real-drive elements (RunSpec.dsc.drive_terms; docs/theory/derivations.md, "Real-drive elements"):
#: "none" the variant as derived for the ideal drive; "spring_bias" the spring-torque feed-forward K^ (x3 - x1) in
#: u (reads K), the per-joint deflection estimate b-hat in x3* and, with a rated drive, no adaptation in a period
#: whose command reaches the rating; "spring_bias_gravity" adds the nominal gravity feed-forward K^-1 h(qd) in x3*
#: (model-based: reads h; Python loop only).
DRIVE_TERMS = ("none", "spring_bias", "spring_bias_gravity")
#: DSCSpec.command_limits: none, or the rotor filter input limited to margin x rating / K ("Command limits")
COMMAND_LIMITS = ("none", "rated")
DEFAULT_BLEND = 2.0  # [s] the soft start from rest on an arm (RunSpec.blend; reference.Blended)
#: Where a derived DSC variant's two rule knobs (link bandwidth, bias rate) come from when neither is given
#: (``RunSpec.dsc.knobs``): "auto" = a shipped nominal-model search for this model and run, else the rule
KNOBS = ("auto", "rule")
DEFAULT_BIAS_RATE = 3.0  # [rad/s] kappa_b of the deflection estimate: gamma_b = kappa_b / (c1 + 1) (derivations.md)
BOX_MARGIN = 0.5  # [rad] the derived DSC laws' default design box: the reference's range widened by this
JOINT_RANGES = "joint_ranges"  # RunSpec.design_box: design on every joint's own range (the printed law's default)
DEFAULT_ARM_RATE = 1000.0  # [Hz] control rate of a multi-joint arm whose model publishes none (a common servo rate)


@dataclass(frozen=True)
class ReferenceSpec:
    """The reference trajectory of a run, per joint i (offsets about ``offset``, or the model's centre).

    ``sinusoid``: qd_i = c_i + amplitude sin(omega t + i * phase_step) (the paper's 0.5 sin(0.5 t) for one joint).
    ``point_to_point``: a quintic move from c to c + move, starting at ``t0`` [s], lasting ``move_duration`` [s].
    ``offset``: the centre c [rad] per joint; None: the model's keyframe ``home`` when it has one, else the
    joint-range midpoints (0 for unlimited joints). A reference that leaves a joint range is refused.
    """

    kind: str = "sinusoid"
    amplitude: float = 0.5
    omega: float = 0.5
    phase_step: float = math.pi / 4
    offset: tuple[float, ...] | None = None
    move: float = 0.5
    t0: float = 0.5
    move_duration: float = 2.0

    def __post_init__(self):
        if self.kind not in ("sinusoid", "point_to_point"):
            raise ConfigError(f"reference '{self.kind}' is unknown; choose one of sinusoid, point_to_point")
        for name in ("amplitude", "omega", "phase_step", "move", "t0", "move_duration"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(f"reference {name} must be finite, got {getattr(self, name)}")
        if self.move_duration <= 0:
            raise ConfigError(f"reference move_duration must be > 0 s, got {self.move_duration}")

    def visited_box(self, centre: np.ndarray, margin: float | None = None) -> tuple[float, float]:
        """(lo, hi) [rad]: one interval holding every joint's reference angles, widened by ``margin`` (default
        :data:`BOX_MARGIN`): the workspace box a bound design for this reference needs."""
        margin = BOX_MARGIN if margin is None else margin
        c = np.asarray(centre, dtype=float)
        lo, hi = (c - abs(self.amplitude), c + abs(self.amplitude)) if self.kind == "sinusoid" else \
            (np.minimum(c, c + self.move), np.maximum(c, c + self.move))
        return float(np.min(lo) - margin), float(np.max(hi) + margin)

    def build(self, n: int, centre: np.ndarray):
        from fjr_mujoco.reference import PointToPoint, Sinusoid
        if self.kind == "sinusoid":
            return Sinusoid(n, amplitude=self.amplitude, omega=self.omega, phase=np.arange(n) * self.phase_step,
                            offset=centre)
        return PointToPoint(centre, centre + self.move, t0=self.t0, duration=self.move_duration)


@dataclass(frozen=True)
class LoopSpec:
    """How the closed loop is stepped and recorded (``RunSpec.loop``); None means "the documented default".

    dt [s]: the physics step (None: at a control rate, min(the model's, :func:`affordable_dt`), shortened so the
    control period is a whole number of steps; else the model's, lowered to what the gain rule needs).
    control_rate [Hz]: how often the controller runs (zero-order hold in between), separate from the physics step;
    inf: every physics step; None: the model's published rate (``<custom><numeric name="control_rate">``, e.g.
    Franka's 1 kHz), else :data:`DEFAULT_ARM_RATE` on a multi-joint arm, else every step (the single link keeps the
    paper's setting). The control period must be a whole number of physics steps (refused otherwise).
    control_every: instead of control_rate, the period as a number of physics steps (the older setting).
    Every gain rule designs for the control period, not the physics step.
    record_every: one record row every that many physics steps; record_rate [Hz]: instead, about that many rows per
    simulated second (inf: every step); neither: min(the control rate, 1 kHz), so a record's size does not grow
    with 1/dt. The divergence test and the peak torque see every step either way.
    backend: "auto" (the compiled loop of :mod:`fjr_mujoco.compiled` when it supports the run, else the Python
    loop, said in the result's ``backend_notes``), "python" or "compiled" (refused, with the reason, when it
    cannot). allow_large_dt: run even if dt is too large for the springs. max_steps: refuse runs of more physics
    steps than this (inf: no limit).
    """

    dt: float | None = None
    control_rate: float | None = None
    control_every: int | None = None
    record_every: int | None = None
    record_rate: float | None = None
    backend: str = "auto"
    allow_large_dt: bool = False
    max_steps: float = 2e7

    def __post_init__(self):
        if self.dt is not None and not (math.isfinite(self.dt) and self.dt > 0):
            raise ConfigError(f"dt must be > 0 s and finite, got {self.dt}")
        if self.control_every is not None and (int(self.control_every) != self.control_every
                                               or self.control_every < 1):
            raise ConfigError(f"control_every (--control-every) must be a whole number >= 1 of physics steps, got "
                              f"{self.control_every}")
        if self.control_rate is not None:
            if not (self.control_rate > 0):  # NaN fails too; inf: every physics step
                raise ConfigError(f"control_rate (--control-rate) must be > 0 Hz (inf: every physics step), got "
                                  f"{self.control_rate}")
            if self.control_every is not None:
                raise ConfigError("give control_rate (--control-rate) or control_every (--control-every), not both")
        if self.record_every is not None and (int(self.record_every) != self.record_every or self.record_every < 1):
            raise ConfigError(f"record_every (--record-every) must be a whole number >= 1 of physics steps, got "
                              f"{self.record_every}")
        if self.backend not in ("auto", "python", "compiled"):
            raise ConfigError(f"backend '{self.backend}' (--backend) is unknown; choose auto, python or compiled")
        if self.record_rate is not None:
            if not (self.record_rate > 0):  # inf: every step
                raise ConfigError(f"record_rate (--record-rate) must be > 0 Hz (inf: every step), got "
                                  f"{self.record_rate}")
            if self.record_every is not None:
                raise ConfigError("give record_every (--record-every) or record_rate (--record-rate), not both")
        if not self.max_steps > 0:  # inf: no limit
            raise ConfigError(f"max_steps (--max-steps) must be > 0 (inf: no limit), got {self.max_steps}")


@dataclass(frozen=True)
class DriveSpec:
    """The motors (``RunSpec.drive``).

    torque_limit: "rated" (the motors' rating in the model, which MuJoCo enforces: ``actuator_forcerange``),
    "none", or values [N m] (one for every motor or one per motor) that replace the rating.
    actuator_delay [s]: every motor applies its command this late (MuJoCo's actuator delay; both loops run it).
    delay_buffer [s]: the motors' history buffer holds delays up to max(this, actuator_delay), so that a
    perturbation ``<joint>.actuator_delay`` (:mod:`fjr_mujoco.perturb`) can set one up to it; a sweep sizes it for
    its spec's largest delay. It changes nothing of the run itself (MuJoCo applies a zero delay at once).
    """

    torque_limit: str | tuple[float, ...] = "rated"
    actuator_delay: float = 0.0
    delay_buffer: float = 0.0

    def __post_init__(self):
        if isinstance(self.torque_limit, str):
            if self.torque_limit not in ("rated", "none"):
                raise ConfigError(f"torque_limit (--torque-limit) '{self.torque_limit}' is unknown; choose rated, "
                                  "none or VALUE[,VALUE...] [N m]")
        else:
            vals = tuple(float(v) for v in self.torque_limit)
            if not vals or any(not (v > 0) for v in vals):
                raise ConfigError(f"torque_limit (--torque-limit) values must be > 0 N m, got {list(vals)}")
            object.__setattr__(self, "torque_limit", vals)
        if not (math.isfinite(self.actuator_delay) and self.actuator_delay >= 0):
            raise ConfigError(f"actuator_delay (--actuator-delay) must be >= 0 s and finite, got {self.actuator_delay}")
        if not (math.isfinite(self.delay_buffer) and self.delay_buffer >= 0):
            raise ConfigError(f"delay_buffer must be >= 0 s and finite, got {self.delay_buffer}")


@dataclass(frozen=True)
class FirstControlSpec:
    """The first virtual control of Theorem 2's DSC law (x2*) and of Theorem 1's backstepping law (x3*): one
    definition for both families (:mod:`fjr_mujoco.controllers.virtual_control`).

    law: one of :data:`fjr_mujoco.controllers.virtual_control.LAWS` (None: "printed" on one joint, with a case or
    with explicit ``gains``, else :data:`fjr_mujoco.tuning.ARM_LAW`); the derived variants take their gains from
    their rule at the run's control period (:func:`fjr_mujoco.tuning.suggest_law`,
    :func:`fjr_mujoco.tuning.suggest_backstepping`). link_weight: "per-joint" or "scalar" weight of the scaled
    variants. link_bandwidth [rad/s]: the DSC rule's link bandwidth, instead of the fastest the control period
    allows (None).
    """

    law: str | None = None
    link_weight: str = "per-joint"
    link_bandwidth: float | None = None

    def __post_init__(self):
        if self.link_weight not in ("per-joint", "scalar"):
            raise ConfigError(f"link weight '{self.link_weight}' (--link-weight) is unknown; choose per-joint or "
                              "scalar")
        if self.link_bandwidth is not None and not (math.isfinite(self.link_bandwidth) and self.link_bandwidth > 0):
            raise ConfigError(f"link_bandwidth (--link-bandwidth) must be > 0 rad/s and finite, got "
                              f"{self.link_bandwidth}")


@dataclass(frozen=True)
class DSCSpec:
    """The DSC family's options (``RunSpec.dsc``; controllers ``dsc`` and ``dsc_nonadaptive``).

    first: the first virtual control (its law is ``--dsc-law``). filter_init: the filters' initial values,
    "eq37" or "printed". theta_bounds: (lo, hi) projection of theta-hat (a robustification, not the printed law).
    drive_terms: the derived variants' real-drive elements, one of :data:`DRIVE_TERMS` (None: "spring_bias" on a
    real drive, else "none"). bias_rate [rad/s]: kappa_b of the deflection estimate (None:
    :data:`DEFAULT_BIAS_RATE`). x4bar_feedforward: None (the printed eq. 54) or b2 [kg m^2], the named reading
    "x4bar' in u" (u += b2 x4bar'; :class:`~fjr_mujoco.controllers.DSCOptions`), not the printed law.
    command_limits: "none" (the default) or "rated": the rotor filter's input limited to the deflection a rated motor
    can hold, |x3c - x1| <= deflection_margin x rating / K per joint, with the compensated errors of command-filtered
    backstepping (docs/theory/derivations.md, "Command limits"; DSCOptions.deflection_limit). rotor_speed_limit
    [rad/s]: None or |x4c| <= that on every joint. filter_rate_limit: None or (R3 [rad/s], R4 [rad/s^2]), the
    filters' rate limits. Any of them needs a derived (scaled) DSC variant.
    knobs: where a derived variant's link bandwidth and bias rate come from when neither is given, one of
    :data:`KNOBS`: "auto" (the nominal-model search's choice shipped for this model and run in
    ``examples/designs/`` when one matches, :func:`fjr_mujoco.designs.shipped_choice`, else the rule for the
    control period) or "rule" (always the rule).
    """

    first: FirstControlSpec = field(default_factory=FirstControlSpec)
    filter_init: str = "eq37"
    theta_bounds: tuple[float, float] | None = None
    drive_terms: str | None = None
    bias_rate: float | None = None
    x4bar_feedforward: float | None = None
    command_limits: str = "none"
    deflection_margin: float = 1.0
    rotor_speed_limit: float | None = None
    filter_rate_limit: tuple[float, float] | None = None
    knobs: str = "auto"

    def __post_init__(self):
        from fjr_mujoco.controllers.dsc import LAWS
        if self.knobs not in KNOBS:
            raise ConfigError(f"knobs '{self.knobs}' (--link-bandwidth) are unknown; choose one of "
                              f"{', '.join(KNOBS)} (or a bandwidth [rad/s])")
        if self.first.law is not None and self.first.law not in LAWS:
            raise ConfigError(f"dsc law '{self.first.law}' (--dsc-law) is unknown; choose one of {', '.join(LAWS)}")
        if self.drive_terms is not None and self.drive_terms not in DRIVE_TERMS:
            raise ConfigError(f"drive terms '{self.drive_terms}' (--drive-terms) are unknown; choose one of "
                              f"{', '.join(DRIVE_TERMS)}")
        if self.bias_rate is not None and not (math.isfinite(self.bias_rate) and self.bias_rate > 0):
            raise ConfigError(f"bias_rate (--bias-rate) must be > 0 rad/s and finite, got {self.bias_rate}")
        b2 = self.x4bar_feedforward
        if b2 is not None and not (isinstance(b2, (int, float)) and not isinstance(b2, bool) and math.isfinite(b2)
                                   and b2 > 0):
            raise ConfigError(f"x4bar_feedforward must be None or b2 > 0 kg m^2 and finite, got {b2!r}")
        if self.command_limits not in COMMAND_LIMITS:
            raise ConfigError(f"command limits '{self.command_limits}' (--command-limits) are unknown; choose one of "
                              f"{', '.join(COMMAND_LIMITS)}")
        if not (math.isfinite(self.deflection_margin) and self.deflection_margin > 0):
            raise ConfigError(f"deflection_margin (--deflection-margin) must be > 0 and finite, got "
                              f"{self.deflection_margin}")
        v = self.rotor_speed_limit
        if v is not None and not v > 0:
            raise ConfigError(f"rotor_speed_limit (--rotor-speed-limit) must be > 0 rad/s, got {v}")
        r = self.filter_rate_limit
        if r is not None:
            r = tuple(float(x) for x in r)
            if len(r) != 2 or not all(x > 0 for x in r):
                raise ConfigError(f"filter_rate_limit (--filter-rate-limit) must be two rates R3,R4 > 0 [rad/s, "
                                  f"rad/s^2] (inf: none), got {list(r)}")
            object.__setattr__(self, "filter_rate_limit", r)

    @property
    def limits_commands(self) -> bool:
        """Any command limit is asked for (command_limits "rated", a rotor speed or a filter rate limit)."""
        return self.command_limits != "none" or self.rotor_speed_limit is not None or self.filter_rate_limit is not None

    @property
    def kappa_b(self) -> float:
        """[rad/s] the bias rate in force (:data:`DEFAULT_BIAS_RATE` when none is given)."""
        return DEFAULT_BIAS_RATE if self.bias_rate is None else self.bias_rate


@dataclass(frozen=True)
class BacksteppingSpec:
    """The backstepping controller's options (``RunSpec.backstepping``).

    first: the first virtual control x3* (its law is ``--x3-law``; printed = eq. 19). law: the step-4 law,
    "corrected" | "printed" | "knownB". cancel_a2: cancel the known part A2 of x3*' in x4* instead of dominating
    it (a departure). theta_bounds: (lo, hi) projection of theta-hat.
    drive_terms, bias_rate: as :class:`DSCSpec`'s (the same flags; "spring_bias" only: the nominal gravity
    feed-forward has no backstepping form), for the rule's variants (docs/theory/derivations.md, "Real-drive
    elements for backstepping"). bias_init: b-hat(0), "deflection" (the measured x3(0) - x1(0); None: this) or
    "zero" (``--bias-init``).
    """

    first: FirstControlSpec = field(default_factory=FirstControlSpec)
    law: str = "corrected"
    cancel_a2: bool = False
    theta_bounds: tuple[float, float] | None = None
    drive_terms: str | None = None
    bias_rate: float | None = None
    bias_init: str | None = None

    def __post_init__(self):
        from fjr_mujoco.controllers.backstepping import BIAS_INITS, X3_LAWS
        if self.first.law is not None and self.first.law not in X3_LAWS:
            raise ConfigError(f"x3 law '{self.first.law}' (--x3-law) is unknown; choose one of {', '.join(X3_LAWS)}")
        if self.bias_init is not None and self.bias_init not in BIAS_INITS:
            raise ConfigError(f"bias init '{self.bias_init}' (--bias-init) is unknown; choose one of "
                              f"{', '.join(BIAS_INITS)}")
        # drive_terms and bias_rate are shared with DSCSpec (one flag each), which checks them

    @property
    def kappa_b(self) -> float:
        """[rad/s] the bias rate in force (:data:`DEFAULT_BIAS_RATE` when none is given)."""
        return DEFAULT_BIAS_RATE if self.bias_rate is None else self.bias_rate


#: The flat option names of a run (the command line's, ``fjr tune --set``'s and :meth:`RunSpec.from_options`'s),
#: in their historical order, each with where it lives in a :class:`RunSpec`: a top-level field (a path of one
#: name) or a field of a part; an option shared by both controller families goes to both.
RUN_OPTIONS: dict[str, tuple[tuple[str, ...], ...]] = {
    "model": (("model",),), "controller": (("controller",),), "case": (("case",),),
    "duration": (("duration",),), "dt": (("loop", "dt"),), "control_every": (("loop", "control_every"),),
    "control_rate": (("loop", "control_rate"),), "torque_limit": (("drive", "torque_limit"),),
    "initial": (("initial",),), "gains": (("gains",),), "gain": (("gain",),), "bounds": (("bounds",),),
    "design_box": (("design_box",),), "filter_init": (("dsc", "filter_init"),),
    "theta_bounds": (("dsc", "theta_bounds"), ("backstepping", "theta_bounds")),
    "law": (("backstepping", "law"),), "cancel_a2": (("backstepping", "cancel_a2"),),
    "dsc_law": (("dsc", "first", "law"),), "x3_law": (("backstepping", "first", "law"),),
    "link_weight": (("dsc", "first", "link_weight"), ("backstepping", "first", "link_weight")),
    "reference": (("reference",),), "transient": (("transient",),),
    "record_every": (("loop", "record_every"),), "record_rate": (("loop", "record_rate"),),
    "backend": (("loop", "backend"),), "allow_large_dt": (("loop", "allow_large_dt"),),
    "max_steps": (("loop", "max_steps"),), "drive_terms": (("dsc", "drive_terms"), ("backstepping", "drive_terms")),
    "bias_rate": (("dsc", "bias_rate"), ("backstepping", "bias_rate")),
    "link_bandwidth": (("dsc", "first", "link_bandwidth"), ("backstepping", "first", "link_bandwidth")),
    "blend": (("blend",),), "actuator_delay": (("drive", "actuator_delay"),),
    "delay_buffer": (("drive", "delay_buffer"),),
    "x4bar_feedforward": (("dsc", "x4bar_feedforward"),), "knobs": (("dsc", "knobs"),),
    "bias_init": (("backstepping", "bias_init"),),
    "command_limits": (("dsc", "command_limits"),), "deflection_margin": (("dsc", "deflection_margin"),),
    "rotor_speed_limit": (("dsc", "rotor_speed_limit"),), "filter_rate_limit": (("dsc", "filter_rate_limit"),),
}
_PARTS = ("loop", "drive", "reference", "dsc", "backstepping")


def _merged(part, changes: dict):
    """``part`` with ``changes`` (nested dicts for nested parts) replaced; each part validates itself."""
    return replace(part, **{k: _merged(getattr(part, k), v) if isinstance(v, dict) else v
                            for k, v in changes.items()})


@dataclass(frozen=True)
class RunSpec:
    """A closed-loop run as the user describes it; None means "the documented default" (see :func:`plan_run`).

    Top level: model: a name under ``models/`` or a path to an MJCF file. controller: a key of
    :data:`CONTROLLERS`. case: the paper's single-link case ("a", "b"), single-joint models only. duration [s].
    initial: "reference" | "rest" | "consistent". blend [s]: the soft start, the reference blended in from the
    initial link angles (None: 2 s from rest on an arm, else 0). transient [s]: start of the metrics window.
    gains: "printed" (the paper's Sec. 5 values) or "suggested" (the DSC gain rule, :mod:`fjr_mujoco.tuning`; for
    backstepping :func:`fjr_mujoco.tuning.suggest_backstepping`). gain: overrides as (name, value) pairs.
    bounds: with a case "printed" | "assumption3", else "design" | "paper". design_box: (lo, hi) [rad] workspace
    of the bound design, or "joint_ranges" (:data:`JOINT_RANGES`: every joint's own range, the printed law's
    default, for any law; None: that default, or for a derived law the box its reference visits).

    Typed parts, each validated on its own: ``loop`` (:class:`LoopSpec`: physics step, control rate, record,
    backend), ``drive`` (:class:`DriveSpec`: torque limit, actuator delay), ``reference``
    (:class:`ReferenceSpec`), and the controller families' options ``dsc`` (:class:`DSCSpec`) and
    ``backstepping`` (:class:`BacksteppingSpec`), which share one definition of the first virtual control
    (:class:`FirstControlSpec`). A family's options are read only by its controllers.

    ``RunSpec.from_options(model, dt=..., dsc_law=...)`` builds one from the flat option names of the command line
    (:data:`RUN_OPTIONS`); :meth:`with_options` replaces options the same way; :meth:`flat` is the flat view.
    """

    model: str
    controller: str = "dsc"
    case: str | None = None
    duration: float = 20.0
    initial: str | None = None
    blend: float | None = None
    transient: float | None = None
    gains: str | None = None
    gain: tuple[tuple[str, float], ...] = ()
    bounds: str | None = None
    design_box: tuple[float, float] | str | None = None
    reference: ReferenceSpec = field(default_factory=ReferenceSpec)
    loop: LoopSpec = field(default_factory=LoopSpec)
    drive: DriveSpec = field(default_factory=DriveSpec)
    dsc: DSCSpec = field(default_factory=DSCSpec)
    backstepping: BacksteppingSpec = field(default_factory=BacksteppingSpec)

    def __post_init__(self):  # the checks across parts (each part checks itself)
        if self.controller not in CONTROLLERS:
            raise ConfigError(f"controller '{self.controller}' is unknown; choose one of {', '.join(CONTROLLERS)}")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ConfigError(f"duration must be > 0 s and finite, got {self.duration}")
        if self.gains is not None and self.gains not in GAIN_CHOICES:
            raise ConfigError(f"gains '{self.gains}' is unknown; choose one of {', '.join(GAIN_CHOICES)}")
        if self.transient is not None and not (math.isfinite(self.transient) and self.transient >= 0):
            raise ConfigError(f"transient (--transient) must be >= 0 s and finite, got {self.transient}")
        if isinstance(self.design_box, str):
            if self.design_box != JOINT_RANGES:
                raise ConfigError(f"design_box '{self.design_box}' is unknown; give (LO, HI) [rad] or "
                                  f"'{JOINT_RANGES}'")
        elif self.design_box is not None:
            lo, hi = self.design_box
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                raise ConfigError(f"design_box (--design-box LO HI) needs finite LO < HI [rad], got {lo:g} {hi:g}")
        if self.design_box is not None:
            if self.case is not None:
                raise ConfigError("design_box (--design-box) needs the automatic bound design; it is not available "
                                  "with a paper case (--case)")
            if self.bounds == "paper":
                raise ConfigError("design_box (--design-box) applies to the designed bounds; it is not available "
                                  "with bounds 'paper'")
        if self.case is not None:
            from fjr_mujoco.paper import CASES
            if self.case not in CASES:
                raise ConfigError(f"case '{self.case}' is unknown; choose one of {', '.join(CASES)}")
            if self.bounds is not None and self.bounds not in CASE_BOUNDS:
                raise ConfigError(f"bounds '{self.bounds}' is not available with a paper case; choose one of "
                                  f"{', '.join(CASE_BOUNDS)}")
            if self.gains == "suggested":
                raise ConfigError("gains 'suggested' needs the automatic bound design; it is not available with a "
                                  "paper case")
        elif self.bounds is not None and self.bounds not in MODEL_BOUNDS:
            raise ConfigError(f"bounds '{self.bounds}' is unknown without a paper case; choose one of "
                              f"{', '.join(MODEL_BOUNDS)} ({', '.join(CASE_BOUNDS)} go with a case)")
        if self.backstepping.bias_init is not None and self.controller != "backstepping":
            raise ConfigError(f"bias init (--bias-init) applies to the backstepping controller, not to "
                              f"'{self.controller}' (the DSC's b-hat starts at 0)")
        if self.backstepping.first.law is not None and self.controller != "backstepping":
            raise ConfigError(f"x3 law (--x3-law) applies to the backstepping controller, not to '{self.controller}' "
                              "(the DSC's variants: --dsc-law)")
        if (self.drive.actuator_delay > 0 or self.drive.delay_buffer > 0) and self.case is not None:
            raise ConfigError("actuator_delay (--actuator-delay) recompiles the model from its file; it is not "
                              "available with a paper case (--case)")
        if self.blend is not None and not (math.isfinite(self.blend) and self.blend >= 0):
            raise ConfigError(f"blend (--blend) must be >= 0 s and finite (0: no soft start), got {self.blend}")

    @classmethod
    def from_options(cls, model: str, **options) -> RunSpec:
        """The spec of ``model`` with flat options (:data:`RUN_OPTIONS`: the command line's names, e.g.
        ``dt``, ``control_rate``, ``dsc_law``, ``torque_limit``), each put in its part; a part may also be given
        whole (``loop=LoopSpec(...)``), the flat options of that part then replacing its fields."""
        return cls(model=model).with_options(**options)

    def with_options(self, **options) -> RunSpec:
        """This spec with flat options (:data:`RUN_OPTIONS`) or whole parts replaced."""
        unknown = [k for k in options if k not in RUN_OPTIONS and k not in _PARTS]
        if unknown:
            raise ConfigError(f"unknown run option(s) {', '.join(unknown)}; choose from {', '.join(RUN_OPTIONS)} "
                              f"(or a whole part: {', '.join(_PARTS)})")
        top: dict = {k: v for k, v in options.items() if k in _PARTS}
        changes: dict = {}
        for name, value in options.items():
            for path in RUN_OPTIONS.get(name, ()) if name not in _PARTS else ():
                if len(path) == 1:
                    top[path[0]] = value
                    continue
                node = changes.setdefault(path[0], {})
                for key in path[1:-1]:
                    node = node.setdefault(key, {})
                node[path[-1]] = value
        for part, change in changes.items():
            top[part] = _merged(top.get(part, getattr(self, part)), change)
        return replace(self, **top)

    def flat(self) -> dict:
        """The spec as one flat dict of :data:`RUN_OPTIONS` (JSON-able but for tuples): the provenance written with
        every run (``RunPlan.describe``), a cache key's source. The options shared by both families are read from
        the controller's own family."""
        fam = self.backstepping if self.controller == "backstepping" else self.dsc
        return {"model": self.model, "controller": self.controller, "case": self.case, "duration": self.duration,
                "dt": self.loop.dt, "control_every": self.loop.control_every,
                "control_rate": self.loop.control_rate, "torque_limit": self.drive.torque_limit,
                "initial": self.initial, "gains": self.gains, "gain": self.gain, "bounds": self.bounds,
                "design_box": self.design_box, "filter_init": self.dsc.filter_init,
                "theta_bounds": fam.theta_bounds, "law": self.backstepping.law,
                "cancel_a2": self.backstepping.cancel_a2, "dsc_law": self.dsc.first.law,
                "x3_law": self.backstepping.first.law, "link_weight": fam.first.link_weight,
                "reference": asdict(self.reference), "transient": self.transient,
                "record_every": self.loop.record_every, "record_rate": self.loop.record_rate,
                "backend": self.loop.backend, "allow_large_dt": self.loop.allow_large_dt,
                "max_steps": self.loop.max_steps, "drive_terms": fam.drive_terms, "bias_rate": fam.kappa_b,
                "link_bandwidth": fam.first.link_bandwidth, "blend": self.blend,
                "actuator_delay": self.drive.actuator_delay, "x4bar_feedforward": self.dsc.x4bar_feedforward,
                "knobs": self.dsc.knobs, "delay_buffer": self.drive.delay_buffer,
                "command_limits": self.dsc.command_limits, "deflection_margin": self.dsc.deflection_margin,
                "rotor_speed_limit": self.dsc.rotor_speed_limit, "filter_rate_limit": self.dsc.filter_rate_limit,
                "bias_init": self.backstepping.bias_init}

    def with_gains(self, overrides: Mapping[str, float]) -> RunSpec:
        """This spec with more gain overrides (later values win)."""
        merged = dict(self.gain) | {str(k): float(v) for k, v in overrides.items()}
        return replace(self, gain=tuple(sorted(merged.items())))


@dataclass(frozen=True)
class RunPlan:
    """What :func:`plan_run` decided on the nominal model (see the module docstring)."""

    spec: RunSpec
    robot: object  # RobotModel at the run's time step (the paper case applied)
    bounds: object  # BoundingFunctions
    design: object | None  # BoundDesign, when the bounds were designed
    suggestion: object | None  # tuning.GainSuggestion (printed law) or LawSuggestion (variants), when a rule is used
    gains: object  # the controller's gains dataclass, overrides applied
    reference: object  # Reference
    disturbance: object | None  # simulate.Disturbance of the paper case
    initial: str
    transient: float
    dsc_options: object | None  # DSCOptions of the DSC-family controllers (law, weight, filters, projection)
    record_every: int
    steps: int
    notes: tuple[str, ...]
    bs_options: object | None = None  # BacksteppingOptions of a backstepping x3* variant (x3_law, link weight)
    control_every: int = 1  # physics steps per control period (from the spec's control rate or control_every)
    knob_search: dict | None = None  # the shipped nominal-model search whose knobs the plan took (knobs "auto")

    @property
    def control_period(self) -> float:
        """[s] the controller's sampling period, control_every physics steps."""
        return self.control_every * self.dt

    @property
    def dt(self) -> float:
        return float(self.robot.model.opt.timestep)

    def at_dt(self, dt: float, *, hold_control_period: bool = False) -> RunPlan:
        """The same run (same controller: gains, bounds, options) at another physics step dt [s]: for step
        convergence checks (:func:`fjr_mujoco.convergence.check_dt`); the record keeps the same time spacing.

        ``hold_control_period``: the controller keeps its sampling period (control_every scaled by the old over
        the new dt, which must be a whole number): only the plant's integration is refined, which is what says
        whether the simulation of this sampled-data loop is converged. Without it the control period shrinks with
        dt (the controller runs faster), which says how far the sampled law is from its continuous-time form."""
        robot = self.robot.with_timestep(dt)
        spacing = self.record_every * self.dt
        spec, what, every = self.spec, "same controller", self.control_every
        if hold_control_period:
            k = self.control_every * self.dt / dt
            if abs(k - round(k)) > 1e-9 * k or round(k) < 1:
                raise ConfigError(f"holding the control period {self.control_period:g} s at dt = "
                                  f"{dt:g} s needs a whole number of steps per period, got {k:.6g} (use a "
                                  "factor 1/k, e.g. 0.5)")
            every = int(round(k))
            what = f"same controller, same control period {self.control_period:g} s"
        return replace(self, spec=spec, robot=robot, steps=int(round(self.spec.duration / dt)), control_every=every,
                       record_every=max(1, int(round(spacing / dt))),
                       notes=(*self.notes, f"rerun at dt = {dt:g} s ({what}) for the step check"))

    def model_knowledge(self, controller) -> str:
        """What the run's controller ``controller`` (built from this plan) and its gains read of the model, from
        the classes' own declarations: "gain rule: ...; bounds: ...; law: ..." (``rule_reads`` of the gain rule
        that made the default gains: a tuning suggestion or the baseline's ``XGains.for_robot``; ``model_reads``
        of the bound design; :meth:`~fjr_mujoco.controllers.base.Controller.knowledge` of the law). Gains given
        in the spec (``gain``: tuned or set) replace the rule's for those names, said by the caller."""
        rule = getattr(type(self.suggestion), "rule_reads", None) if self.suggestion is not None else \
            getattr(type(self.gains), "rule_reads", None)
        out = [f"gain rule: {rule}" if rule else "gain rule: none (the paper's printed gains)"]
        if self.bounds is not None:
            out.append(f"bounds: {type(self.design).model_reads}" if self.design is not None
                       else "bounds: none (the paper's phi)")
        if self.knob_search is not None:
            out.append(f"knobs: {self.knob_search['reads']}")
        out.append(f"law: {controller.knowledge()}")
        return "; ".join(out)

    def describe(self) -> dict:
        """JSON-able provenance: the spec and what was decided."""
        return {"spec": self.spec.flat(), "dt": self.dt, "control_every": self.control_every,
                "control_period": self.control_period,
                "torque_limit": [float(v) if np.isfinite(v) else None for v in self.robot.torque_limit],
                "initial": self.initial, "transient": self.transient, "record_every": self.record_every,
                "notes": list(self.notes), **({"knob_search": self.knob_search} if self.knob_search else {})}


@dataclass
class Run:
    """A run ready to simulate: the plant, the controller, the reference and the loop settings."""

    plan: RunPlan
    robot: object  # the plant (RobotModel), possibly perturbed
    controller: object  # Controller
    reference: object
    disturbance: object | None
    control_every: int
    initial: object | None = None  # an explicit simulate.InitialState replacing the plan's mode (build_run)

    def simulate(self, *, meta: dict | None = None, progress: Callable[[float], None] | None = None):
        from fjr_mujoco.simulate import simulate
        return simulate(self.robot, self.controller, self.reference, duration=self.plan.spec.duration,
                        initial=self.initial if self.initial is not None else self.plan.initial,
                        control_every=self.control_every,
                        record_every=self.plan.record_every, disturbance=self.disturbance,
                        backend=self.plan.spec.loop.backend,
                        meta={"run": self.plan.describe(), **(meta or {})}, progress=progress)


# ---- controllers ----------------------------------------------------------------------------------------------
@dataclass
class Planning:
    """What :func:`plan_run` has decided when a controller entry plans its law and gains (``ControllerEntry.plan``
    reads the spec and the nominal robot, and sets the fields below it owns; mutable while the plan is made)."""

    spec: RunSpec
    robot: object  # RobotModel, the paper case applied, on the model's own step
    notes: list[str]
    design: object | None  # BoundDesign, when the bounds were designed
    bounds: object | None  # BoundingFunctions (a law's rule may replace them)
    period: float | None  # [s] the control period, when a control rate sets it (control_timing)
    dt: float | None  # [s] the physics step decided so far (None: the model's, or the law's rule decides)
    control_every: int  # physics steps per control period
    suggestion: object | None = None  # the gain rule's suggestion, when one is used
    dsc_options: object | None = None  # DSCOptions of the DSC family
    bs_options: object | None = None  # BacksteppingOptions of a backstepping x3* variant
    derived_dsc: bool = False  # a derived DSC variant: its real-drive elements apply (RunSpec.dsc.drive_terms)
    rule_gains: bool = False  # the printed DSC law with its gain rule's gains (initial state default "consistent")

    @property
    def rule_dt(self) -> float:
        """[s] the control period a gain rule designs for (the physics step must be decided)."""
        return self.period if self.period is not None else self.control_every * self.dt


def first_law(first: FirstControlSpec, spec: RunSpec, robot) -> str:
    """The first virtual control's law in force: the given one, else "printed" on one joint, with a case or with
    explicit gains (printed: the paper's; suggested: the printed law's rule), else :data:`ARM_LAW`."""
    return first.law or ("printed" if spec.case is not None or robot.n == 1 or spec.gains is not None else ARM_LAW)


@dataclass(frozen=True)
class ControllerEntry:
    """How the builder makes one kind of controller.

    default_gains(plan_parts) -> gains dataclass (before overrides); build(plan) -> Controller.
    plan(planning) -> None: the controller's law and gain decisions on the nominal model (:class:`Planning`: a
    rule's gains, time step and bounds, the family's options, their notes); the default: the DSC family's planning
    with ``uses_gain_rule``, else the stated gains (the DSC gain rule refused). design_law(spec, robot) -> how the
    bound design's note names the derived law it is designed for, None when the law is not a derived variant (its
    bounds then cover the joint ranges).
    model_based: the controller uses the nominal model (M, C, h from Pinocchio): every output says so.
    """

    description: str
    default_gains: Callable[[dict], object]
    build: Callable[[RunPlan], object]
    model_based: bool = False
    uses_gain_rule: bool = False  # the DSC family: its law and gains planned by the DSC's rules (RunSpec.dsc)
    uses_bounds: bool = True  # it needs the bounding functions phi0, phi1, phi2 (the adaptive laws)
    plan: Callable[[Planning], None] | None = None  # None: the DSC family's with uses_gain_rule, else stated gains
    design_law: Callable[[RunSpec, object], str | None] | None = None  # None: likewise

    def __post_init__(self):
        if self.plan is None:
            object.__setattr__(self, "plan", _plan_dsc if self.uses_gain_rule else _plan_stated)
        if self.design_law is None:
            object.__setattr__(self, "design_law", _dsc_design_law if self.uses_gain_rule else _no_design_law)


def _refuse_dsc_law(s: RunSpec) -> None:
    if s.dsc.first.law is not None:
        raise ConfigError(f"dsc law (--dsc-law) applies to the DSC controllers, not to '{s.controller}'")


def _shipped_knobs(s: RunSpec, entry: ControllerEntry, robot, notes: list[str]) -> tuple[RunSpec, dict | None]:
    """Knobs "auto": the DSC rule's link bandwidth and bias rate from the nominal-model search shipped for this
    model and run (:func:`fjr_mujoco.designs.shipped_choice`), when neither is given and one matches; else
    ``s`` unchanged (the rule for the control period decides, said in a note when the law is a derived one)."""
    o = s.dsc
    if not entry.uses_gain_rule or o.knobs != "auto" or o.first.link_bandwidth is not None \
            or o.bias_rate is not None or first_law(o.first, s, robot) == "printed":
        return s, None
    from fjr_mujoco.designs import shipped_choice
    found = shipped_choice(s, robot)
    if found is None:
        notes.append("knobs: the rule's link bandwidth and bias rate for the control period (no nominal-model "
                     "search is shipped for this model and run; --link-bandwidth search runs one)")
        return s, None
    record, where = found
    best = record["chosen"]
    notes.append(f"knobs: link bandwidth {best['link_bandwidth']:.4g} rad/s and bias rate {best['bias_rate']:g} "
                 f"rad/s, the nominal-model search shipped in {where} ({record['evaluations']} simulations of the "
                 f"nominal model at design time; the rule's own bandwidth {record['rate_bandwidth']:.4g} rad/s: "
                 "--link-bandwidth rule)")
    info = {"file": where, "reads": record["reads"], "evaluations": record["evaluations"],
            "horizon": record["horizon"], "rate_bandwidth": record["rate_bandwidth"], "chosen": best,
            "command": record["command"]}
    return s.with_options(link_bandwidth=float(best["link_bandwidth"]), bias_rate=float(best["bias_rate"])), info


def _plan_stated(p: Planning) -> None:
    """A controller with its stated gains (the paper's, or its ``XGains.for_robot``): no gain rule of its own."""
    s = p.spec
    _refuse_dsc_law(s)
    if s.gains == "suggested":
        raise ConfigError(f"gains 'suggested' (the DSC gain rule) is not available for controller '{s.controller}'")


def _afford(p: Planning, what: str, tail: str) -> None:
    """The physics step a derived law's rule starts from, when none is decided yet (:func:`affordable_dt`)."""
    if p.dt is None:
        robot = p.robot
        p.dt = affordable_dt(robot)
        p.notes.append(f"dt = {p.dt:g} s for the {what}: min(the model's {robot.model.opt.timestep:g} s, "
                       f"0.01 / omega_max = {0.01 / robot.fastest_mode():.3g} s on the 1-2-5 scale){tail}")


def _plan_dsc(p: Planning, *, printed_gains_note: bool = False) -> None:
    """Theorem 2's family: a derived variant of the first virtual control with its rule's gains at the control
    period (:func:`fjr_mujoco.tuning.suggest_law`), or the printed eq. (41) with the paper's or the rule's gains."""
    s, robot, notes, o = p.spec, p.robot, p.notes, p.spec.dsc
    law = first_law(o.first, s, robot)
    if law != "printed":
        # a derived variant of Theorem 2 (docs/theory/derivations.md): its gains come from the rule that starts from
        # the affordable step, never the paper's
        if s.gains is not None:
            raise ConfigError(f"dsc law '{law}' takes its gains from its own rule (tuning.suggest_law); gains "
                              f"'{s.gains}' go with the printed law (--dsc-law printed)")
        if p.design is None:
            raise ConfigError(f"dsc law '{law}' needs the designed bounds (bounds 'design')")
        from fjr_mujoco.tuning import suggest_law
        _afford(p, f"{law} law", "; set dt to trade error for speed (docs/results/law_tradeoff.md)")
        rule_dt = p.rule_dt
        per_joint = o.first.link_weight == "per-joint"
        if o.first.link_bandwidth is not None:
            sug = suggest_law(robot, p.design, law=law, bandwidth=o.first.link_bandwidth, per_joint=per_joint)
            if sug.dt < rule_dt * (1 - 1e-9):
                notes.append(f"link bandwidth {o.first.link_bandwidth:g} rad/s (--link-bandwidth): the rule asks "
                             f"for a control period <= {sug.dt:.3g} s; this run's is {rule_dt:g} s (kept)")
        else:
            sug = suggest_law(robot, p.design, law=law, dt=rule_dt, per_joint=per_joint)
        p.suggestion, p.bounds, p.derived_dsc = sug, sug.bounds, True
        notes.append(f"law: {law}, a derived variant of Theorem 2 (not the printed eq. 41; --dsc-law printed "
                     f"for the paper's): {sug.summary()}")
        p.dsc_options = replace(sug.options, filter_init=o.filter_init, theta_bounds=o.theta_bounds,
                                x4bar_feedforward=o.x4bar_feedforward)
        return
    gains_choice = s.gains or ("printed" if s.case is not None or robot.n == 1 else "suggested")
    from fjr_mujoco.controllers import DSCOptions
    p.dsc_options = DSCOptions(filter_init=o.filter_init, theta_bounds=o.theta_bounds,
                               x4bar_feedforward=o.x4bar_feedforward)
    if robot.n > 1 and s.case is None:
        notes.append("law: the printed eq. (41) (the arms' default is the derived variant "
                     f"{ARM_LAW}: --dsc-law {ARM_LAW})")
    if gains_choice == "suggested":
        if p.design is None:
            raise ConfigError("gains 'suggested' needs the designed bounds (bounds 'design')")
        from fjr_mujoco.tuning import suggest_gains
        p.suggestion = sug = suggest_gains(p.design)
        p.rule_gains = True
        notes.append(sug.summary())
        if p.period is not None and sug.dt_max < p.period:
            notes.append(f"the suggested gains need a control period <= {sug.dt_max:.3g} s; this run's is "
                         f"{p.period:g} s (the control rate is kept: the sampled loop may diverge)")
        elif p.dt is None and sug.dt_max < robot.model.opt.timestep:
            p.dt = sug.dt_max
            notes.append(f"dt lowered from the model's {robot.model.opt.timestep:g} s to {p.dt:.3g} s for the "
                         "suggested gains (set dt to override)")
    elif printed_gains_note:
        notes.append("gains: the paper's printed Sec. 5 values (DSCGains defaults)")


def _plan_backstepping(p: Planning) -> None:
    """Theorem 1: a derived variant of x3* (docs/theory/derivations.md, "Theorem 1 variants"), or the printed x3*
    (19) with explicitly suggested gains, takes the gains of tuning.suggest_backstepping at the control period;
    else the paper's gains."""
    s, robot, notes, o = p.spec, p.robot, p.notes, p.spec.backstepping
    _refuse_dsc_law(s)
    law = first_law(o.first, s, robot)
    if law == "printed" and s.gains != "suggested":
        if robot.n > 1 and s.case is None:
            notes.append("law: backstepping with the printed x3* (19) and the paper's gains (the arms' default is "
                         f"the derived variant {ARM_LAW} with its rule's gains: --x3-law {ARM_LAW})")
        return
    if s.gains == "printed":
        raise ConfigError(f"x3 law '{law}' takes its gains from its own rule (tuning.suggest_backstepping); "
                          "gains 'printed' go with the printed law (--x3-law printed)")
    if p.design is None:
        raise ConfigError(f"backstepping x3 law '{law}' with the rule's gains needs the designed bounds "
                          "(bounds 'design')")
    from fjr_mujoco.tuning import suggest_backstepping
    _afford(p, f"backstepping {law} x3 law", ", as the DSC variants; set dt to trade error for speed")
    sug = suggest_backstepping(robot, p.design, dt=p.rule_dt, x3_law=law,
                               per_joint=o.first.link_weight == "per-joint", cancel_a2=o.cancel_a2,
                               bandwidth=o.first.link_bandwidth)
    if o.first.link_bandwidth is not None:
        notes.append(f"link bandwidth {o.first.link_bandwidth:g} rad/s (given: --link-bandwidth), not the rule's: "
                     f"its sampled linearised loop has min damping {sug.report['linear_min_damping']:.3f} (the rule "
                     f"asks >= {sug.report['zeta_min']:g})")
    p.suggestion, p.bounds, p.bs_options = sug, sug.bounds, sug.options
    what = ("a derived variant of Theorem 1 (not the printed eq. 19; --x3-law printed for the paper's)"
            if law != "printed" else "the printed eq. (19)")
    notes.append(f"law: {law}, {what}: {sug.summary()}")


def _dsc_design_law(s: RunSpec, robot) -> str | None:
    law = first_law(s.dsc.first, s, robot)
    return None if law == "printed" else f"the {law} law's"


def _no_design_law(s: RunSpec, robot) -> None:
    return None


def _bs_design_law(s: RunSpec, robot) -> str | None:
    law = first_law(s.backstepping.first, s, robot)
    return None if law == "printed" else f"the backstepping {law} x3 law's"


def _dsc_gains(parts: dict):
    from fjr_mujoco.controllers import DSCGains
    return parts["suggestion"].gains if parts["suggestion"] is not None else DSCGains()


def _dsc(plan: RunPlan):
    from fjr_mujoco.controllers import DSCController
    return DSCController(plan.robot.n, plan.bounds, plan.gains, plan.dsc_options, nominal=_nominal(plan))


def _nominal(plan: RunPlan):
    """The nominal model, for the DSC options that read it (gravity_feedforward), else None."""
    if plan.dsc_options is None or not plan.dsc_options.gravity_feedforward:
        return None
    from fjr_mujoco.controllers.nominal import NominalModel
    return NominalModel(plan.robot)


def _bs_gains(parts: dict):
    from fjr_mujoco.controllers.backstepping import BacksteppingGains
    from fjr_mujoco.tuning import BacksteppingSuggestion
    sug = parts["suggestion"]
    return sug.gains if isinstance(sug, BacksteppingSuggestion) else BacksteppingGains()


def _backstepping(plan: RunPlan):
    """Theorem 1's controller; b2 (the only plant constant it uses) from the paper case or the model's rotors, and
    so law knownB's B: the case's J (b1 = b2, the paper's constants) with a case, else the model's rotor inertias."""
    from fjr_mujoco.controllers.backstepping import (
        BacksteppingBounds,
        BacksteppingController,
        BacksteppingOptions,
        paper_case_constants,
    )
    s, robot = plan.spec, plan.robot
    constants = paper_case_constants(s.case) if s.case else BacksteppingBounds(b2=float(max(robot.rotor_inertia)))
    base = plan.bs_options if plan.bs_options is not None else BacksteppingOptions()
    o = s.backstepping
    options = replace(base, cancel_a2=o.cancel_a2, theta_bounds=o.theta_bounds,
                      rotor_inertia=None if s.case else tuple(float(b) for b in robot.rotor_inertia))
    return BacksteppingController(robot.n, plan.bounds, constants, plan.gains, law=o.law, options=options)


def _dsc_frozen_gains(parts: dict):
    from dataclasses import asdict

    from fjr_mujoco.controllers import DSCNonadaptiveGains
    base = parts["suggestion"].gains if parts["suggestion"] is not None else None
    return DSCNonadaptiveGains(**asdict(base)) if base is not None else DSCNonadaptiveGains()


def _dsc_frozen(plan: RunPlan):
    from fjr_mujoco.controllers import DSCNonadaptiveController
    return DSCNonadaptiveController(plan.robot.n, plan.bounds, plan.gains, plan.dsc_options, nominal=_nominal(plan))


def _baseline(name: str, description: str) -> ControllerEntry:
    """A model-based baseline of :data:`fjr_mujoco.controllers.BASELINES`: ``XGains.for_robot`` on the nominal robot,
    ``X.from_robot(nominal robot, gains)`` (the controller keeps that nominal model under a perturbed plant)."""
    def gains(parts: dict):
        from fjr_mujoco.controllers import BASELINES
        return BASELINES[name][1].for_robot(parts["robot"])

    def build(plan: RunPlan):
        from fjr_mujoco.controllers import BASELINES
        return BASELINES[name][0].from_robot(plan.robot, plan.gains)

    return ControllerEntry(description, gains, build, model_based=True, uses_bounds=False)


CONTROLLERS: dict[str, ControllerEntry] = {
    "dsc": ControllerEntry("adaptive dynamic surface control, Theorem 2 (eq. 54)", _dsc_gains, _dsc,
                           uses_gain_rule=True, plan=partial(_plan_dsc, printed_gains_note=True)),
    "backstepping": ControllerEntry("adaptive backstepping, Theorem 1 (eq. 32)", _bs_gains, _backstepping,
                                    plan=_plan_backstepping, design_law=_bs_design_law),
    "dsc_nonadaptive": ControllerEntry("the paper's DSC with theta-hat frozen at theta-hat(0)", _dsc_frozen_gains,
                                       _dsc_frozen, uses_gain_rule=True),
}


def _register_baselines() -> None:
    """Every model-based baseline of :data:`fjr_mujoco.controllers.BASELINES` (its class's ``description`` and
    ``source``); a new baseline is registered by its entry there (docs/contributing.md)."""
    from fjr_mujoco.controllers import BASELINES
    for name, (cls, _gains) in BASELINES.items():
        if name not in CONTROLLERS:
            CONTROLLERS[name] = _baseline(name, f"{cls.description} ({cls.source})")


def register_controller(name: str, entry: ControllerEntry) -> None:
    """Add a controller kind (used by the baselines and by user code)."""
    CONTROLLERS[name] = entry


def apply_overrides(gains, overrides: Mapping[str, float], controller: str):
    """``gains`` with the named fields replaced; unknown names are refused with the list of valid ones."""
    names = [f.name for f in fields(gains)]
    for k in overrides:
        if k not in names:
            raise ConfigError(f"unknown gain '{k}'; gains of {controller}: {', '.join(names)}")
    return replace(gains, **overrides)


# ---- the builder ----------------------------------------------------------------------------------------------
def affordable_dt(robot) -> float:
    """Default step of the derived DSC variants: min(the model's step, 0.01 / omega_max) with omega_max the fastest
    spring mode (:meth:`RobotModel.fastest_mode`), rounded to the nearest value of the 1-2-5 scale.

    The variants' rule (:func:`fjr_mujoco.tuning.suggest`) sets the link-loop bandwidth from the step (w_l ~ 1/dt),
    so dt is what trades error for speed; dt omega_max ~ 0.01 is where the measured trade-off
    (docs/results/law_tradeoff.md) reaches max |z1| <= 1e-2 rad on every shipped arm: two_link_planar 5e-4 s,
    three_link 1e-4 s, panda_flex 1e-5 s (two_link_paper keeps its 1e-3 s).
    """
    target = 0.01 / robot.fastest_mode()
    exp = math.floor(math.log10(target))
    ladder = [m * 10.0 ** e for e in (exp - 1, exp, exp + 1) for m in (1.0, 2.0, 5.0)]
    nice = min(ladder, key=lambda v: abs(math.log(v / target)))
    return float(min(float(robot.model.opt.timestep), float(f"{nice:.3g}")))


def control_timing(spec: RunSpec, robot, notes: list[str]) -> tuple[float | None, float | None, int]:
    """(control period [s] or None, physics step dt [s] or None, physics steps per control period) of a run.

    A finite control rate (the spec's, else the model's published one, else :data:`DEFAULT_ARM_RATE` on a
    multi-joint arm without a paper case): the period is 1 / rate and dt the spec's, or min(the model's step,
    :func:`affordable_dt`: dt omega_max ~ 0.01 for the fastest spring mode) shortened to the next whole fraction of
    the period; a spec dt that does not divide the period is refused. Otherwise (rate inf, control_every given, or
    one joint without a rate: the paper's control at every step) the period is None (control_every steps of the dt
    decided later) and dt the spec's (None: decided by the caller, as before)."""
    loop = spec.loop
    rate = loop.control_rate
    if rate is None and loop.control_every is None:
        rate = robot.control_rate
        if rate is not None:
            notes.append(f"control rate: {rate:g} Hz, the model's published rate (--control-rate to change)")
        elif robot.n > 1 and spec.case is None:
            rate = DEFAULT_ARM_RATE
            notes.append(f"control rate: {rate:g} Hz (the default on arms whose model publishes none; "
                         "--control-rate to change)")
    if rate is None or not math.isfinite(rate):
        return None, loop.dt, int(loop.control_every or 1)
    period = 1.0 / rate
    if loop.dt is not None:
        k = period / loop.dt
        if round(k) < 1 or abs(k - round(k)) > 1e-9 * k:
            raise ConfigError(f"{robot.source}: the control period 1 / {rate:g} Hz = {period:g} s is not a whole "
                              f"number of physics steps dt = {loop.dt:g} s (ratio {k:.6g}); choose dt = period / k "
                              f"for a whole k (e.g. {period / max(1, math.ceil(k - 1e-9)):.6g} s), or another rate")
        return period, float(loop.dt), int(round(k))
    target = min(float(robot.model.opt.timestep), affordable_dt(robot))
    k = max(1, math.ceil(period / target * (1 - 1e-12)))
    dt = period / k
    notes.append(f"dt = {dt:.6g} s: the control period {period:g} s in {k} physics step(s) of at most min(the "
                 f"model's {robot.model.opt.timestep:g} s, 0.01 / omega_max = {0.01 / robot.fastest_mode():.3g} s "
                 "on the 1-2-5 scale), for the spring modes")
    return period, dt, k


def apply_torque_limit(robot, limit, notes: list[str]):
    """The robot with the run's motor torque limit (``RunSpec.drive.torque_limit``) as MuJoCo actuator limits."""
    if limit == "rated":
        rated = robot.torque_limit
        if np.all(np.isinf(rated)):
            notes.append("torque limit: none (the model gives no motor rating)")
        else:
            notes.append(f"torque limit: the model's rating {[float(v) for v in rated]} N m, enforced by MuJoCo "
                         "(--torque-limit none to lift it)")
        return robot
    if limit == "none":
        return robot.with_torque_limit(np.inf)
    vals = np.asarray(limit, dtype=float)
    if vals.size not in (1, robot.n):
        raise ConfigError(f"{robot.source}: torque_limit (--torque-limit) needs 1 or {robot.n} values (one per "
                          f"motor: {', '.join(robot.joint_names)}), got {vals.size}")
    notes.append(f"torque limit: {vals.tolist()} N m (given), enforced by MuJoCo")
    return robot.with_torque_limit(vals)


def reference_centre(robot) -> tuple[np.ndarray, str]:
    """(n,) centre of the reference [rad] and where it came from: keyframe ``home``, else the joint-range midpoints
    (0 for unlimited joints; see RobotModel.home_or_midpoints)."""
    return robot.home_or_midpoints()


def _drive_terms(s: RunSpec, robot, derived_dsc: bool, options, gains, control_every: int, notes: list[str]):
    """The DSC options with the real-drive elements of ``s.dsc.drive_terms`` (None: "spring_bias" for a derived DSC
    variant on a real drive, a control period longer than the physics step or a rated motor, else "none")."""
    if not derived_dsc:
        if s.dsc.drive_terms not in (None, "none") and s.controller != "backstepping":  # its own: _bs_drive_terms
            raise ConfigError(f"drive terms '{s.dsc.drive_terms}' (--drive-terms) apply to the derived DSC variants "
                              f"(--dsc-law {ARM_LAW} and the others), not to controller '{s.controller}' with "
                              f"this law")
        return options
    rated = bool(np.any(np.isfinite(robot.torque_limit)))
    real = control_every > 1 or rated
    drive = s.dsc.drive_terms or ("spring_bias" if real else "none")
    if drive == "none":
        if s.dsc.drive_terms is None:
            notes.append("drive terms: none (an ideal drive: control every physics step, no rating; --drive-terms "
                         "spring_bias for the real-drive elements)")
        return options
    gamma_b = s.dsc.kappa_b / (gains.c1 + 1)
    K, lim = robot.stiffness, robot.torque_limit
    # |b-hat_i| <= max_j rating_j / K_j: a deflection the rated motors cannot hold is not learnt (derivations.md)
    bound = float(np.max((lim / K)[np.isfinite(lim)])) if rated else None
    out = replace(options, spring_feedforward=tuple(float(k) for k in K), bias_gain=gamma_b, bias_bound=bound,
                   saturation_freeze=tuple(float(x) for x in lim) if rated else None,
                   gravity_feedforward=drive == "spring_bias_gravity")
    why = "" if s.dsc.drive_terms else " (the default on a real drive; --drive-terms none for the variant alone)"
    notes.append(f"drive terms: {drive}{why}: u += K^ (x3 - x1) with the model's K; x3* += b-hat, b-hat' = "
                 f"-gamma_b z2, gamma_b = {s.dsc.kappa_b:g} / (c1 + 1) = {gamma_b:.4g}"
                 + (f", |b-hat| <= max(rating / K) = {bound:.3g} rad" if rated else "")
                 + ("; theta-hat and b-hat held in a period whose command reaches the rating" if rated else "")
                 + ("; x3* += K^-1 h(qd) of the nominal model (model-based)" if drive == "spring_bias_gravity"
                    else "") + f". Law reads: {out.reads()}")
    return out


def _command_limits(s: RunSpec, robot, derived_dsc: bool, options, notes: list[str]):
    """The DSC options with the command limits of ``s.dsc`` (docs/theory/derivations.md, "Command limits")."""
    d = s.dsc
    if not d.limits_commands:
        return options
    if not derived_dsc or options is None or not options.scaled:
        raise ConfigError(f"command limits (--command-limits, --rotor-speed-limit, --filter-rate-limit) apply to the "
                          f"derived (scaled) DSC variants (--dsc-law {ARM_LAW}), not to controller '{s.controller}' "
                          "with this law")
    K, lim = robot.stiffness, robot.torque_limit
    deflection = None
    if d.command_limits == "rated":
        if not np.all(np.isfinite(lim)):
            raise ConfigError("command limits 'rated' (--command-limits) need a rated motor on every joint (the "
                              f"deflection limit is margin x rating / K); ratings {lim.tolist()} N m")
        deflection = tuple(float(x) for x in d.deflection_margin * lim / K)
    speed = None if d.rotor_speed_limit is None else (float(d.rotor_speed_limit),)
    out = replace(options, deflection_limit=deflection, rotor_speed_limit=speed,
                  filter_rate_limit=d.filter_rate_limit)
    parts = []
    if deflection is not None:
        parts.append(f"|x3c - x1| <= {d.deflection_margin:g} x rating / K = "
                     + " / ".join(f"{x:.3g}" for x in deflection) + " rad")
    if speed is not None:
        parts.append(f"|x4c| <= {speed[0]:g} rad/s")
    if d.filter_rate_limit is not None:
        parts.append(f"|x3bar'| <= {d.filter_rate_limit[0]:g} rad/s, |x4bar'| <= {d.filter_rate_limit[1]:g} rad/s^2")
    notes.append("command limits (not the printed law; docs/theory/derivations.md, 'Command limits'): "
                 + "; ".join(parts) + "; theta-hat and b-hat driven by the compensated error v2 = z2 - xi2")
    return out


def _bs_drive_terms(s: RunSpec, robot, options, gains, control_every: int, notes: list[str]):
    """The backstepping options with the real-drive elements of ``s.backstepping.drive_terms`` (None: "spring_bias"
    for a variant with the rule's gains on a real drive, as :func:`_drive_terms` for the DSC; docs/theory/
    derivations.md, "Real-drive elements for backstepping")."""
    o = s.backstepping
    if o.drive_terms == "spring_bias_gravity":
        raise ConfigError("drive terms 'spring_bias_gravity' (--drive-terms) have no backstepping form (x4* would "
                          "need the derivatives of h(qd)); choose spring_bias or none")
    if options is None:  # the printed law with the paper's gains
        if o.drive_terms not in (None, "none"):
            raise ConfigError(f"drive terms '{o.drive_terms}' (--drive-terms) apply to backstepping with its rule's "
                              f"gains (--x3-law {ARM_LAW} and the others, or --gains suggested)")
        return options
    rated = bool(np.any(np.isfinite(robot.torque_limit)))
    real = control_every > 1 or rated
    drive = o.drive_terms or ("spring_bias" if real else "none")
    if drive == "none":
        if o.drive_terms is None:
            notes.append("drive terms: none (an ideal drive: control every physics step, no rating; --drive-terms "
                         "spring_bias for the real-drive elements)")
        return options
    gamma_b = o.kappa_b / (gains.c1 + 1)
    K, lim = robot.stiffness, robot.torque_limit
    bound = float(np.max((lim / K)[np.isfinite(lim)])) if rated else None
    out = replace(options, spring_feedforward=tuple(float(k) for k in K), bias_gain=gamma_b, bias_bound=bound,
                  bias_init=o.bias_init or "deflection",
                  saturation_freeze=tuple(float(x) for x in lim) if rated else None)
    why = "" if o.drive_terms else " (the default on a real drive; --drive-terms none for the variant alone)"
    notes.append(f"drive terms: {drive}{why}: u += K^ (x3 - x1) with the model's K; x3* += b-hat, b-hat' = "
                 f"-gamma_b z2, gamma_b = {o.kappa_b:g} / (c1 + 1) = {gamma_b:.4g}, and x4* += b-hat'"
                 + (f", |b-hat| <= max(rating / K) = {bound:.3g} rad" if rated else "")
                 + f", b-hat(0) = {'0' if o.bias_init == 'zero' else 'the measured deflection'} (--bias-init)"
                 + ("; theta-hat and b-hat held in a period whose command reaches the rating" if rated else "")
                 + f". Law reads: {out.reads()}")
    return out


@lru_cache(maxsize=16)
def plan_run(spec: RunSpec) -> RunPlan:
    """Decide everything about ``spec`` on the nominal model; raises ConfigError/GainError/ModelError on bad input.

    Defaults (each recorded as a note when taken): bounds "printed" with a case, else designed on ``design_box``,
    or the box the reference visits widened by BOX_MARGIN for the derived laws, or the joint ranges; the DSC
    law printed on one joint, with a case or with explicit gains, else ARM_LAW with the gains of its rule at
    :func:`affordable_dt`; backstepping likewise (x3 law printed on one joint, with a case or with explicit
    gains, else ARM_LAW with :func:`fjr_mujoco.tuning.suggest_backstepping` at :func:`affordable_dt`); the printed
    law's gains "printed" with a case or on one joint, else its rule (whose time step is taken when it is below the
    model's); initial state "consistent" with the printed law's rule,
    else "reference"; metrics window from min(5 s, duration / 4); one record row every ceil(steps / 1e6) steps.
    """
    from fjr_mujoco.robot import load_robot
    from fjr_mujoco.simulate import check_timestep

    s = spec
    entry = CONTROLLERS[s.controller]
    notes: list[str] = []
    robot = load_robot(s.model)
    s, knob_search = _shipped_knobs(s, entry, robot, notes)
    disturbance = None
    design = None
    if s.reference.offset is not None:
        centre = np.broadcast_to(np.asarray(s.reference.offset, dtype=float), (robot.n,)).copy()
    else:
        centre, where = reference_centre(robot)
        if np.any(centre != 0) or robot.n > 1:
            notes.append(f"reference: {s.reference.kind} about {where} (q = {np.round(centre, 4).tolist()})")
    derived_name = entry.design_law(s, robot)  # the derived law the bounds are designed for, if any
    if s.case is not None:
        from fjr_mujoco.paper import paper_bounds, paper_case
        if robot.n != 1:
            raise ConfigError(f"{robot.source}: the paper's case '{s.case}' is a single-link case; this model has "
                              f"{robot.n} flexible joints ({', '.join(robot.joint_names)})")
        pc = paper_case(s.case, robot)
        robot, disturbance = pc.robot, pc.disturbance
        bchoice = s.bounds or "printed"
        bounds = paper_bounds(s.case, bchoice)
        notes.append(f"bounds: the paper's Sec. 5 phi_i ({bchoice}), not designed")
    elif not entry.uses_bounds:
        if s.bounds is not None or s.design_box is not None:
            raise ConfigError(f"controller '{s.controller}' uses the nominal model, not bounding functions: bounds "
                              "and design box (--bounds, --design-box) do not apply")
        bounds = None
    elif (s.bounds or "design") == "paper":
        from fjr_mujoco.bounds import paper_single_link_bounds
        bounds = paper_single_link_bounds()
        notes.append("bounds: the paper's single-link phi0 = sin^2 q1 + q1^2, phi1 = 0, phi2 = q2'^2 (not designed)")
    else:
        from fjr_mujoco.design import design_bounds
        q_range = None if s.design_box == JOINT_RANGES else s.design_box
        if s.design_box is None and derived_name is not None:
            q_range = s.reference.visited_box(centre)
            notes.append(f"bounds designed on the box the reference visits, widened by {BOX_MARGIN:g} rad: q in "
                         f"[{q_range[0]:.3g}, {q_range[1]:.3g}] rad ({derived_name} default; --design-box to "
                         "change)")
        design = design_bounds(robot, q_range=q_range)
        bounds = design.bounding_functions()
        notes.append(design.summary())
    period, dt, control_every = control_timing(s, robot, notes)
    planning = Planning(spec=s, robot=robot, notes=notes, design=design, bounds=bounds, period=period, dt=dt,
                        control_every=control_every)
    entry.plan(planning)  # the controller's law and gains: its rule's (with the step it needs) or the stated ones
    bounds, suggestion, dt = planning.bounds, planning.suggestion, planning.dt
    if entry.model_based:
        notes.append(f"controller {s.controller} is model-based: it uses the nominal model of {robot.source} (M, C, g "
                     "from Pinocchio, K, J, B from the MJCF) and keeps it under a perturbed plant")
    parts = {"robot": robot, "design": design, "suggestion": suggestion}
    gains = apply_overrides(entry.default_gains(parts), dict(s.gain), s.controller)
    robot = apply_torque_limit(robot, s.drive.torque_limit, notes)
    dsc_options = _drive_terms(s, robot, planning.derived_dsc, planning.dsc_options, gains, control_every, notes)
    dsc_options = _command_limits(s, robot, planning.derived_dsc, dsc_options, notes)
    bs_options = planning.bs_options if s.controller != "backstepping" else \
        _bs_drive_terms(s, robot, planning.bs_options, gains, control_every, notes)
    if dt is not None:
        robot = robot.with_timestep(dt)
    delay = s.drive.actuator_delay
    if delay > 0 or s.drive.delay_buffer > 0:
        robot = robot.with_actuator_delay(delay, buffer=s.drive.delay_buffer)
    if delay > 0:
        steps_late = delay / float(robot.model.opt.timestep)
        notes.append(f"actuator delay: every motor applies its command {delay:g} s late (MuJoCo's "
                     f"actuator delay, {steps_late:.3g} physics steps)")
    if not s.loop.allow_large_dt:
        check_timestep(robot)
    dt = float(robot.model.opt.timestep)
    reference = s.reference.build(robot.n, centre)
    robot.check_reference_in_ranges(reference, s.duration)  # refused, naming the joint and its range
    rule_gains = planning.rule_gains
    initial = s.initial or ("consistent" if rule_gains else "reference")
    if s.initial is None:
        notes.append(f"initial state: {initial} (the default " + ("with the printed law's gain rule)" if rule_gains
                                                                    else "here; 'consistent' with the printed law's "
                                                                         "gain rule)"))
    from fjr_mujoco.simulate import INITIAL_MODES
    if initial not in INITIAL_MODES:
        raise ConfigError(f"initial state '{initial}' is unknown; choose one of {', '.join(INITIAL_MODES)}")
    blend = s.blend if s.blend is not None else (DEFAULT_BLEND if initial == "rest" and robot.n > 1 else 0.0)
    if blend > 0:
        if initial == "consistent":
            raise ConfigError("blend (--blend, the soft start) starts the reference from the initial link angles; "
                              "the 'consistent' initial state is solved from the reference itself: use 'rest' or "
                              "'reference'")
        from fjr_mujoco.reference import Blended
        q_start = np.zeros(robot.n) if initial == "rest" else reference(0.0).qd
        reference = Blended(reference, q_start, blend)
        why = "" if s.blend is not None else " (the default from rest on an arm; --blend 0 for none)"
        notes.append(f"soft start: the reference blends in from the initial link angles over {blend:g} s{why}")
    if s.transient is None:
        transient = min(DEFAULT_TRANSIENT, 0.25 * s.duration)
        if transient < DEFAULT_TRANSIENT:
            notes.append(f"metrics window: t >= {transient:g} s (default min(5 s, duration / 4) for a "
                         f"{s.duration:g} s run)")
    else:
        transient = float(s.transient)
    steps = int(round(s.duration / dt))
    from fjr_mujoco.simulate import resolve_record_every
    record_every = resolve_record_every(dt, control_every, s.loop.record_every, s.loop.record_rate)
    if s.loop.record_every is None and s.loop.record_rate is None and record_every > 1:
        notes.append(f"record: one row every {record_every} steps, at min(the control rate, 1 kHz) (the divergence "
                     "test and the peak torque still see every step)")
    plan = RunPlan(spec=s, robot=robot, bounds=bounds, design=design, suggestion=suggestion, gains=gains,
                   reference=reference, disturbance=disturbance, initial=initial, transient=transient,
                   dsc_options=dsc_options, record_every=record_every, steps=steps, notes=tuple(notes),
                   bs_options=bs_options, control_every=control_every, knob_search=knob_search)
    if steps > s.loop.max_steps:
        cost = measured_step_cost(plan)
        estimate = (f"about {steps * cost / 3600:.3g} h at the {cost * 1e6:.3g} us/step measured on this machine"
                    if math.isfinite(cost) else "its speed could not be measured: the loop diverges within 5000 steps")
        raise ConfigError(
            f"{robot.source}: {s.duration:g} s at dt = {dt:.3g} s is {steps:.3g} physics steps (more than the "
            f"limit of {s.loop.max_steps:.3g}; {estimate}); shorten the duration, or raise the step limit "
            "(--max-steps)")
    return plan


def measured_step_cost(plan: RunPlan, steps: int = 5000) -> float:
    """Wall time per physics step [s] of this run's closed loop, measured now on this machine (its backend;
    :func:`fjr_mujoco.simulate.estimate_step_cost`), NaN when it diverges within ``steps``."""
    from fjr_mujoco.simulate import estimate_step_cost
    run = build_run(plan)
    return estimate_step_cost(run.robot, run.controller, run.reference, steps=steps, backend=plan.spec.loop.backend,
                              initial=plan.initial)


def build_run(plan: RunPlan | RunSpec, *, plant=None, disturbance=None, nonideal=None,
              rng: np.random.Generator | None = None, initial=None,
              wrap: Callable[[object], object] | None = None) -> Run:
    """The controller and plant of one run.

    plant: the robot to simulate (default the plan's nominal robot); a perturbed copy is put on the plan's time
    step (a copy of it; a plant already on that step is used as given). The controller is always built from the
    nominal plan. disturbance: replaces the paper case's.
    nonideal: a :class:`~fjr_mujoco.controllers.nonideal.NonIdeal` wrapped around the controller (its noise from
    ``rng``); its ``control_every`` sets the control period.
    initial: a :class:`~fjr_mujoco.simulate.InitialState` to start from instead of the plan's initial mode (a
    grid of starts, e.g. a basin study; a spec names modes only, so that it stays hashable).
    wrap: ``wrap(controller) -> Controller`` put around the built controller last (e.g. a timer of its compute
    calls); a wrapped controller runs on the Python loop (the compiled loop compiles the laws it knows).
    """
    if isinstance(plan, RunSpec):
        plan = plan_run(plan)
    entry = CONTROLLERS[plan.spec.controller]
    controller = entry.build(plan)
    control_every = plan.control_every
    if nonideal is not None and not nonideal.is_ideal:
        from fjr_mujoco.controllers.nonideal import NonIdealController
        controller = NonIdealController(controller, nonideal, rng)
    if nonideal is not None:
        control_every = int(nonideal.control_every) * control_every
    if wrap is not None:
        controller = wrap(controller)
    if plant is None:
        robot = plan.robot
    elif float(plant.model.opt.timestep) == float(plan.dt):  # already on the plan's step (a sweep's own copy)
        robot = plant
    else:
        robot = plant.with_timestep(plan.dt)
    return Run(plan=plan, robot=robot, controller=controller, reference=plan.reference,
               disturbance=disturbance if disturbance is not None else plan.disturbance,
               control_every=control_every, initial=initial)


_register_baselines()

__all__ = ["CONTROLLERS", "DEFAULT_ARM_RATE", "RUN_OPTIONS", "BacksteppingSpec", "ControllerEntry", "DSCSpec",
           "DriveSpec", "FirstControlSpec", "LoopSpec", "Planning", "ReferenceSpec", "Run", "RunPlan", "RunSpec",
           "apply_overrides", "apply_torque_limit", "build_run", "control_timing", "first_law",
           "plan_run", "reference_centre", "register_controller"]
