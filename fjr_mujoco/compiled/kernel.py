"""Kernels: a controller in compiled form (its law, parameters and states), the registry of kernel builders, and
what a run needs to have one."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields

import mujoco
import numpy as np

from fjr_mujoco.compiled.reference import ref_params
from fjr_mujoco.controllers.base import Controller
from fjr_mujoco.errors import ConfigError
from fjr_mujoco.reference import Reference
from fjr_mujoco.robot import RobotModel
from fjr_mujoco.stepping import TorqueTerms

#: Physics steps per mj_step call between two looks from Python (Ctrl-C, progress, divergence), at most.
CHUNK = 20_000
#: The first chunk's steps: the chunks double from it to CHUNK, so a run that stops (diverges) at step k has
#: stepped at most max(FIRST_CHUNK, k) steps more (MuJoCo goes on stepping the rest of a chunk after the callback
#: stopped; a diverged plant steps slowly), and a long run costs a handful of extra looks.
FIRST_CHUNK = 500


def chunk_steps(done: int, steps: int, chunk: int = CHUNK) -> int:
    """Steps of the next chunk of a run of ``steps`` steps after ``done``: doubling from FIRST_CHUNK, at most
    ``chunk``. The callback's steps do not depend on where a chunk ends (a kernel's ``before_chunk`` draws the
    periods of its chunk in order), so neither does the result."""
    return min(chunk, steps - done, max(FIRST_CHUNK, done))


@dataclass(frozen=True)
class Kernel:
    """A controller in compiled form.

    ``law(t, meas, ref, params, state, u, sig, dt_ctrl)``: a numba-jitted function; ``meas`` (4, n) rows q1, q1',
    q2, q2'; ``ref`` (4, n) rows qd, qd', qd'', qd'''; writes the torque into ``u`` (n,) and the logged signals into
    ``sig`` (flat, in ``signals`` order), then advances ``state`` over ``dt_ctrl`` [s] (what ``compute`` followed by
    ``advance`` does). ``state`` is filled by ``pack_state(controller)`` after the Python ``reset``; ``signals``:
    (name, shape) in the controller's signal order. ``params`` is copied into each simulation's buffer, so a law may
    keep scratch space at its end.
    """

    key: str
    law: Callable
    params: np.ndarray
    nstate: int
    pack_state: Callable[[Controller], np.ndarray]
    signals: tuple[tuple[str, tuple[int, ...]], ...]
    needs_jerk: bool = False
    needs_snap: bool = False
    """The law reads ``ref`` (5, n) with row 4 the snap qd'''' and every row as ``Reference.sample(t, 4)`` computes it
    (:func:`ref_eval_order4`). ``ref`` is (5, n) for every law; the others read rows 0-3."""
    at_period: Callable[[np.ndarray, float], np.ndarray] | None = None
    """Optional: params for a given control period [s] (constants the law would otherwise recompute every step)."""
    before_chunk: Callable[[np.ndarray, int, int], None] | None = None
    """Optional: called by the loop with the run's sim buffer, the first step and the number of steps before each
    chunk of steps runs (the non-ideal wrapper draws its numpy noise there, :mod:`fjr_mujoco.compiled.laws.nonideal`);
    ``simulate_batch`` calls it for each member before each of the batch's chunks, as the lone loop does."""

    @property
    def nsig(self) -> int:
        return sum(math.prod(s) for _, s in self.signals)


_REGISTRY: dict[type, Callable[[Controller], Kernel]] = {}


def register_kernel(cls: type, builder: Callable[[Controller], Kernel]) -> None:
    """Make controllers of exactly class ``cls`` compilable: ``builder(controller)`` returns their Kernel or raises
    ConfigError naming what it cannot compile."""
    _REGISTRY[cls] = builder


def kernel_for(controller: Controller) -> Kernel:
    """The controller's Kernel (registry by exact class, else its ``fast_kernel()``); ConfigError if none."""
    builder = _REGISTRY.get(type(controller))
    if builder is not None:
        return builder(controller)
    if hasattr(controller, "fast_kernel"):
        return controller.fast_kernel()
    raise ConfigError(f"controller {type(controller).__name__} ('{controller.name}') has no compiled kernel")


def compiled_kernel(robot: RobotModel, controller: Controller, reference: Reference, disturbance) -> Kernel:
    """The controller's Kernel for this run; ConfigError saying why when the run has no compiled form."""
    if disturbance is not None:
        for name in ("f1", "f2"):
            f = getattr(disturbance, name)
            if f is not None and type(f) is not TorqueTerms:
                raise ConfigError(f"disturbance {name} ('{disturbance.description}') is a Python function; only "
                                  "TorqueTerms (a cos q + c + s sin(w t + ph)) have a compiled form")
    own = getattr(controller, "reference", None)
    if isinstance(own, Reference) and own.describe() != reference.describe():
        raise ConfigError("the controller's own reference differs from the simulated one (the compiled law uses "
                          "the latter)")
    actuator_clamp(robot)
    kernel = kernel_for(controller)
    ref_params(reference)
    return kernel


def actuator_clamp(robot: RobotModel) -> np.ndarray:
    """(4, n) [ctrl lo, ctrl hi, force lo, force hi] of the robot's motors, -inf / inf where a limit is off: what the
    callback applies to the commanded torque to get MuJoCo's ``actuator_force`` (ctrl clipped to ctrlrange when
    ctrllimited, force = ctrl for a plain motor of gain 1, then clipped to forcerange when forcelimited, each clip
    as MuJoCo's ``mju_clip``). ConfigError for a motor whose force is not that (activation dynamics, a bias, a gain
    other than 1, actuator damping, or clamping disabled), which the callback cannot mirror. A motor with MuJoCo's
    actuator ``delay`` applies the clamp to an earlier command, read from MuJoCo's history buffer; the callback
    then reads the applied torque from ``actuator_force`` instead (:data:`fjr_mujoco.compiled.buffer.H_DELAYED`)."""
    m = robot.model
    a = np.asarray(robot.actuator_id)
    if m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_CLAMPCTRL):
        raise ConfigError("the model disables ctrl clamping (clampctrl): the applied torque is not mirrored")
    for what, bad in (("activation dynamics", m.actuator_dyntype[a] != 0),
                      ("a bias", m.actuator_biastype[a] != 0),
                      ("a gain other than 1", (m.actuator_gaintype[a] != 0) | (m.actuator_gainprm[a, 0] != 1.0)),
                      ("actuator damping", np.asarray(getattr(m, "actuator_damping", np.zeros(m.nu)))[a] != 0)):
        if np.any(bad):
            raise ConfigError(f"a motor with {what}: the callback does not mirror MuJoCo's applied torque")
    out = np.empty((4, len(a)))
    for row, (lim, rng) in enumerate(((m.actuator_ctrllimited[a], m.actuator_ctrlrange[a]),
                                      (m.actuator_forcelimited[a], m.actuator_forcerange[a]))):
        on = np.asarray(lim, dtype=bool)
        out[2 * row] = np.where(on, rng[:, 0], -np.inf)
        out[2 * row + 1] = np.where(on, rng[:, 1], np.inf)
    return out


def unsupported(robot: RobotModel, controller: Controller, reference: Reference, disturbance) -> str | None:
    """Why this run cannot use the compiled backend, or None when it can (:func:`compiled_kernel`'s reason)."""
    try:
        compiled_kernel(robot, controller, reference, disturbance)
    except ConfigError as exc:
        return str(exc)
    return None


def poly_coeffs(phi, which: str, who: str) -> list[float]:
    from fjr_mujoco.bounds import PolynomialBounds
    if type(phi) is not PolynomialBounds:
        raise ConfigError(f"{who}: {which} is a {type(phi).__name__}; only PolynomialBounds have a compiled form")
    return [phi.const, phi.q2, phi.sin2, phi.v2, phi.v4]


def check_options(options, known: tuple[str, ...], who: str) -> None:
    """Refuse options the compiled law does not implement: any field beyond ``known`` that is not at its default
    (the defaults are the printed law, which is what the kernel computes)."""
    default = type(options)()
    extra = [f.name for f in fields(options) if f.name not in known
             and getattr(options, f.name) != getattr(default, f.name)]
    if extra:
        raise ConfigError(f"{who}: option(s) {', '.join(f'{k}={getattr(options, k)!r}' for k in extra)} have no "
                          "compiled form")
