"""The compiled closed loop: the control law and the controller's own states run inside ``mj_step``.

Design. A numba ``@cfunc`` is installed as MuJoCo's control callback (``mujoco.set_mjcb_control``); MuJoCo calls
it once per physics step after the position and velocity sensors and before actuation, so it sees the same fresh
``sensordata`` as the Python loop's ``mj_step1``. Per step it does what :func:`fjr_mujoco.simulate._python_loop`
does: reference, control law every ``control_every`` steps (with the exact zero-order-hold update of the
controller's states), the divergence test (same limits, non-finite values), the per-joint peak |u|, one record row
every ``record_every`` steps (and the row at which a run stops), then ``ctrl``. Python steps ``mj_step(m, d,
nstep=chunk)`` and looks at the outcome between chunks (divergence, MuJoCo's bad-acceleration counter, Ctrl-C).
The step, the reference and the built-in laws are inlined into the callback (numba's ``inline="always"``), so
one step is one function: a call that passes numpy arrays costs about 40 ns in numba. Only the generated
dynamics stay calls. A registered law without that flag works too, as one call.

Per-simulation state. Everything the callback reads or writes lives in a float64 buffer of the simulation (the
*sim buffer*: header, law parameters, controller states, held torque and signals, reference parameters, peak |u|)
and a record array; the buffer's address and a magic word sit in ``mjData.userdata`` (2 words). Parallel
simulations (``mujoco.batch.Batch``) never share state: each has its own userdata row. A MjData without the magic
word (any other simulation, a Python-path run, or after MuJoCo's automatic reset on a bad acceleration zeroed the
userdata) is left untouched by the callback. The model needs ``nuserdata >= 2``: :func:`with_userdata` makes an
exact copy of any compiled model with that size (its MJB image with the one size field changed, checked).

Raw pointers. The callback gets ``mjModel*``/``mjData*``; the offsets of ``time``, ``warning[BADQACC].number``,
``ctrl``, ``qfrc_applied``, ``userdata`` and ``sensordata`` inside ``mjData`` are found once per process by
scanning a probe MjData for the numpy arrays' addresses (and for sentinel values written into ``time`` and the
counter), and :func:`verify_layout` checks them against every simulation's own MjData before its first step; a
mismatch raises :class:`LayoutError` and nothing is stepped.

What compiles (:func:`unsupported` says why not, and ``simulate(backend="compiled")`` refuses with that reason):
:class:`~fjr_mujoco.controllers.dsc.DSCController` (its options ``filter_init``, ``theta_bounds``; any other
option at a non-default value is refused), :class:`~fjr_mujoco.controllers.backstepping.BacksteppingController`
(every law and option, any n: CasADi's graph of the law's pieces written out as numba code by
:mod:`fjr_mujoco._bs_numba`),
with :class:`~fjr_mujoco.bounds.PolynomialBounds` bounding functions, the five model-based baselines on their
nominal model (:mod:`fjr_mujoco.fast_baselines`), references :class:`~fjr_mujoco.reference.Sinusoid` and
:class:`~fjr_mujoco.reference.PointToPoint` (degree 5), the Euler-family
integrators (RK4 calls the callback at every stage), and disturbances given as
:class:`~fjr_mujoco.simulate.TorqueTerms` (those of :func:`~fjr_mujoco.perturb.make_disturbance` and the paper's
case b). The non-ideal sensing wrapper compiles around any of these (:mod:`fjr_mujoco.fast_nonideal`: its numpy
noise is drawn in Python between chunks, ``Kernel.before_chunk``; one simulation at a time). A controller class
can be added with :func:`register_kernel` (a builder returning a :class:`Kernel`) or by giving the controller a
``fast_kernel()`` method.

The control callback is global to the process: compiled runs install it for their duration and restore the
previous one, so Python-path runs before and after are unaffected (and, inside, ignored by it: no magic word), but
two compiled runs must not step in different Python threads at once; run them in processes or in one
:func:`fjr_mujoco.batch.simulate_batch`.
"""

from __future__ import annotations

import ctypes
import math
import os
import sys
import tempfile
import time as _time
from collections.abc import Callable
from dataclasses import dataclass, fields

import mujoco
import numpy as np

from fjr_mujoco.controllers.base import Controller, Measurement
from fjr_mujoco.errors import ConfigError, SimulationError
from fjr_mujoco.reference import PointToPoint, Reference, Sinusoid
from fjr_mujoco.robot import USERDATA_WORDS, RobotModel

try:  # numba is a dependency; without it only the Python backend works
    import numba
    from numba import njit, types
    from numba.core import cgutils
    from numba.extending import intrinsic
    NUMBA_ERROR = None
except ImportError as _exc:  # pragma: no cover - exercised only where numba is missing
    numba = None
    NUMBA_ERROR = f"numba cannot be imported ({_exc}); install numba or use backend='python'"

#: Words of mjData.userdata the fast path uses: [magic, address of the sim buffer] (models loaded by
#: fjr_mujoco.robot have them; :func:`with_userdata` makes a copy of any other model that has them).
MAGIC = 0x46_4A_52_66_61_73_74_31  # "FJRfast1"
#: Physics steps per mj_step call between two looks from Python (Ctrl-C, progress, divergence).
CHUNK = 20_000


class LayoutError(SimulationError):
    """The mjData field offsets the compiled callback would use do not match this MjData."""


# ---------------------------------------------------------------------------------------------------------------
# mjData layout, found and verified
# ---------------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DataLayout:
    """Byte offsets inside ``mjData`` of the fields the callback uses."""

    time: int
    badqacc_number: int
    warning: int
    ctrl: int
    qfrc_applied: int
    userdata: int
    sensordata: int

    POINTERS = ("ctrl", "qfrc_applied", "userdata", "sensordata")
    """``warning``: of ``warning[0]`` (mjWarningStat {int lastinfo; int number}[NWARNING]), from
    ``badqacc_number`` and MuJoCo's declaration; verified with a sentinel in every counter."""


_PROBE_XML = """<mujoco><size nuserdata="3"/><worldbody><body><joint name="a"/><geom size=".1" mass="1"/>
<body pos="0 0 .2"><joint name="b"/><geom size=".1" mass="1"/></body></body></worldbody>
<actuator><motor joint="a"/><general joint="b" dyntype="filter"/></actuator>
<sensor><jointpos joint="a"/><jointvel joint="b"/></sensor>
</mujoco>"""
_TIME_SENTINEL = 1234.56789012345
_COUNT_SENTINEL = 0x2345_6789


def _badqacc(d: mujoco.MjData):
    return d.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)]


def _warning_base(badqacc_number: int) -> int:
    """Offset of ``warning[0]`` from that of ``warning[BADQACC].number``, by MuJoCo's declaration of mjWarningStat
    (two ints, ``number`` the second); LayoutError if the declaration is not that."""
    from mujoco.introspect import structs
    decl = [(f.name, getattr(f.type, "name", None)) for f in structs.STRUCTS["mjWarningStat"].fields]
    if decl != [("lastinfo", "int"), ("number", "int")]:
        raise LayoutError(f"mjWarningStat is declared as {decl}, expected (int lastinfo, int number)")
    return badqacc_number - 4 - 8 * int(mujoco.mjtWarning.mjWARN_BADQACC)


def warning_numbers(layout: DataLayout, d: mujoco.MjData) -> np.ndarray:
    """(NWARNING,) MuJoCo's warning counters of d, read through the verified layout (one copy, no per-warning
    Python objects)."""
    nw = len(d.warning)
    raw = (ctypes.c_int32 * (2 * nw)).from_address(d._address + layout.warning)
    return np.frombuffer(raw, dtype=np.int32)[1::2].astype(np.int64)


def counts_by_name(numbers: np.ndarray) -> dict[str, int]:
    """Warning counters (NWARNING,) as simulate's ``warning_counts`` gives them: name -> count, those > 0."""
    return {mujoco.mjtWarning(i).name: int(c) for i, c in enumerate(numbers) if c > 0}


def _pointer_offsets_from(anchor: str, anchor_offset: int) -> dict[str, int]:
    """Offsets of the pointer fields, from ``anchor``'s offset and MuJoCo's own declaration of mjData
    (``mujoco.introspect``): every field from the anchor to the last one used is a pointer (8 bytes)."""
    from mujoco.introspect import structs
    decl = structs.STRUCTS["mjData"].fields
    names = [f.name for f in decl]
    i0 = names.index(anchor)
    out = {}
    for name in DataLayout.POINTERS:
        i = names.index(name)
        between = decl[min(i0, i):max(i0, i) + 1]
        if any(type(f.type).__name__ != "PointerType" for f in between):
            raise LayoutError(f"mjData declaration: fields between {anchor} and {name} are not all pointers")
        out[name] = anchor_offset + 8 * (i - i0)
    return out


def find_layout() -> DataLayout:
    """Locate the fields in a probe MjData and verify them there.

    ``time`` and ``warning[BADQACC].number``: sentinel values written into them, found by a word-by-word scan of
    the struct from its start (each must occur once). The pointers: the scan also finds the word holding
    ``qvel``'s address (the first array that no zero-sized array can alias), and the others follow from MuJoCo's
    declaration order (a zero-sized array shares its neighbour's address, so scanning for each would be ambiguous).
    The scan stops at ``qvel``, which lies inside the struct.
    """
    m = mujoco.MjModel.from_xml_string(_PROBE_XML)
    d = mujoco.MjData(m)
    d.time = _TIME_SENTINEL
    _badqacc(d).number = _COUNT_SENTINEL
    qvel = d.qvel.ctypes.data
    base, found, hits = d._address, {}, {"time": 0, "badqacc_number": 0}
    limit = 1 << 24
    off = 0
    while "qvel" not in found:
        if off >= limit:
            raise LayoutError(f"mjData: qvel not found in the first {limit} bytes")
        if ctypes.c_uint64.from_address(base + off).value == qvel:
            found["qvel"] = off
        if ctypes.c_double.from_address(base + off).value == _TIME_SENTINEL:
            hits["time"] += 1
            found.setdefault("time", off)
        for half in (0, 4):
            if ctypes.c_int32.from_address(base + off + half).value == _COUNT_SENTINEL:
                hits["badqacc_number"] += 1
                found.setdefault("badqacc_number", off + half)
        off += 8
    if any(v != 1 for v in hits.values()):
        raise LayoutError(f"mjData scan: time / warning counter found {hits} times before qvel (expected once)")
    layout = DataLayout(time=found["time"], badqacc_number=found["badqacc_number"],
                        warning=_warning_base(found["badqacc_number"]), **_pointer_offsets_from("qvel", found["qvel"]))
    verify_layout(layout, d)
    return layout


def _sentinels_ok(layout: DataLayout, d: mujoco.MjData) -> list[str]:
    bad = []
    base = d._address
    for name in DataLayout.POINTERS:
        arr = getattr(d, name)
        if arr.size and ctypes.c_uint64.from_address(base + getattr(layout, name)).value != arr.ctypes.data:
            bad.append(name)
    t0, c0 = d.time, _badqacc(d).number
    counts = [w.number for w in d.warning]
    try:
        d.time = _TIME_SENTINEL
        _badqacc(d).number = _COUNT_SENTINEL
        if ctypes.c_double.from_address(base + layout.time).value != _TIME_SENTINEL:
            bad.append("time")
        if ctypes.c_int32.from_address(base + layout.badqacc_number).value != _COUNT_SENTINEL:
            bad.append("badqacc_number")
        for j, w in enumerate(d.warning):  # a different sentinel in each counter, each found where it must be
            w.number = _COUNT_SENTINEL + j
        if any(ctypes.c_int32.from_address(base + layout.warning + 8 * j + 4).value != _COUNT_SENTINEL + j
               for j in range(len(counts))):
            bad.append("warning")
    finally:
        for w, c in zip(d.warning, counts, strict=True):
            w.number = c
        d.time, _badqacc(d).number = t0, c0
    return bad


def verify_layout(layout: DataLayout, d: mujoco.MjData) -> None:
    """Raise :class:`LayoutError` unless every offset of ``layout`` points at that field of ``d``."""
    if d.userdata.size < USERDATA_WORDS or d.sensordata.size == 0 or d.ctrl.size == 0:
        raise LayoutError(f"MjData has nuserdata = {d.userdata.size} (needs >= {USERDATA_WORDS}), "
                          f"{d.sensordata.size} sensor values and {d.ctrl.size} controls; see with_userdata()")
    bad = _sentinels_ok(layout, d)
    if bad:
        raise LayoutError(f"mjData layout check failed for {', '.join(bad)} (MuJoCo {mujoco.__version__}): the "
                          "compiled callback would read or write the wrong memory; nothing was stepped")


_LAYOUT: DataLayout | None = None


def data_layout() -> DataLayout:
    """The process's verified layout (found once)."""
    global _LAYOUT
    if _LAYOUT is None:
        _LAYOUT = find_layout()
    return _LAYOUT


# ---------------------------------------------------------------------------------------------------------------
# a model copy with room in userdata
# ---------------------------------------------------------------------------------------------------------------
def _mjb(m: mujoco.MjModel) -> np.ndarray:
    buf = np.zeros(mujoco.mj_sizeModel(m), np.uint8)
    mujoco.mj_saveModel(m, None, buf)
    return buf


_NUSERDATA_AT: int | None = None


def _nuserdata_offset() -> int:
    """Byte offset of the nuserdata size in an MJB image: where two models differing only in it differ."""
    global _NUSERDATA_AT
    if _NUSERDATA_AT is None:
        xml = '<mujoco><size nuserdata="{}"/><worldbody><body><joint/><geom size=".1"/></body></worldbody></mujoco>'
        a, b = (_mjb(mujoco.MjModel.from_xml_string(xml.format(k))) for k in (3, 517))
        diff = np.nonzero(a != b)[0]
        if a.size != b.size or diff.size == 0 or diff[-1] - diff[0] >= 8 \
                or a[diff[0]:diff[0] + 8].view(np.int64)[0] != 3:
            raise LayoutError(f"cannot locate nuserdata in MuJoCo {mujoco.__version__}'s model image")
        _NUSERDATA_AT = int(diff[0])
    return _NUSERDATA_AT


_COPIES: dict[int, tuple[mujoco.MjModel, np.ndarray, mujoco.MjModel]] = {}


def with_userdata(model: mujoco.MjModel, nuserdata: int = USERDATA_WORDS) -> mujoco.MjModel:
    """``model`` itself if it has ``nuserdata`` words of userdata, else an exact copy that has (only that size
    differs; checked on the copy's own model image). The shipped MJCF files are not touched. The last few copies
    are reused while the original's model image is unchanged."""
    if model.nuserdata >= nuserdata:
        return model
    at = _nuserdata_offset()
    img = _mjb(model)
    hit = _COPIES.get(id(model))
    if hit is not None and hit[0] is model and np.array_equal(hit[1], img) and hit[2].nuserdata == nuserdata:
        return hit[2]
    original = img.copy()
    if img[at:at + 8].view(np.int64)[0] != model.nuserdata:
        raise LayoutError("model image: nuserdata is not where the probe found it")
    img[at:at + 8] = np.array([nuserdata], np.int64).view(np.uint8)
    fd, path = tempfile.mkstemp(suffix=".mjb")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(img.tobytes())
        copy = mujoco.MjModel.from_binary_path(path)
    finally:
        os.unlink(path)
    back = _mjb(copy)
    back[at:at + 8] = np.array([model.nuserdata], np.int64).view(np.uint8)
    if copy.nuserdata != nuserdata or back.size != img.size or not np.array_equal(back, original):
        raise LayoutError("copy of the model with a larger nuserdata differs from the original")
    if len(_COPIES) >= 8:
        _COPIES.pop(next(iter(_COPIES)))
    _COPIES[id(model)] = (model, original, copy)
    return copy


# ---------------------------------------------------------------------------------------------------------------
# kernels: a compiled law, its parameters and its states
# ---------------------------------------------------------------------------------------------------------------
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
    chunk of steps runs (the non-ideal wrapper draws its numpy noise there, :mod:`fjr_mujoco.fast_nonideal`). A
    kernel with it runs one simulation at a time (``simulate_batch`` refuses it)."""

    @property
    def nsig(self) -> int:
        return sum(math.prod(s) for _, s in self.signals)

    @property
    def batchable(self) -> bool:
        """Whether members of a ``simulate_batch`` may run this kernel (not one that draws between chunks)."""
        return self.before_chunk is None


_REGISTRY: dict[type, Callable[[Controller], Kernel]] = {}


def register_kernel(cls: type, builder: Callable[[Controller], Kernel]) -> None:
    """Make controllers of exactly class ``cls`` compilable: ``builder(controller)`` returns their Kernel or raises
    ConfigError naming what it cannot compile."""
    _REGISTRY[cls] = builder


def kernel_for(controller: Controller) -> Kernel:
    """The controller's Kernel (registry by exact class, else its ``fast_kernel()``); ConfigError if none."""
    if NUMBA_ERROR:
        raise ConfigError(NUMBA_ERROR)
    builder = _REGISTRY.get(type(controller))
    if builder is not None:
        return builder(controller)
    if hasattr(controller, "fast_kernel"):
        return controller.fast_kernel()
    raise ConfigError(f"controller {type(controller).__name__} ('{controller.name}') has no compiled kernel")


def compiled_kernel(robot: RobotModel, controller: Controller, reference: Reference, disturbance) -> Kernel:
    """The controller's Kernel for this run; ConfigError saying why when the run has no compiled form."""
    if NUMBA_ERROR:
        raise ConfigError(NUMBA_ERROR)
    if robot.model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
        raise ConfigError("the RK4 integrator calls the control callback at each of its stages (use Euler or "
                          "implicit)")
    if disturbance is not None:
        from fjr_mujoco.simulate import TorqueTerms
        for name in ("f1", "f2"):
            f = getattr(disturbance, name)
            if f is not None and type(f) is not TorqueTerms:
                raise ConfigError(f"disturbance {name} ('{disturbance.description}') is a Python function; only "
                                  "TorqueTerms (a cos q + c + s sin(w t + ph)) have a compiled form")
    own = getattr(controller, "reference", None)
    if isinstance(own, Reference) and own.describe() != reference.describe():
        raise ConfigError("the controller's own reference differs from the simulated one (the compiled law uses "
                          "the latter)")
    kernel = kernel_for(controller)
    _ref_params(reference)
    return kernel


def unsupported(robot: RobotModel, controller: Controller, reference: Reference, disturbance) -> str | None:
    """Why this run cannot use the compiled backend, or None when it can (:func:`compiled_kernel`'s reason)."""
    try:
        compiled_kernel(robot, controller, reference, disturbance)
    except ConfigError as exc:
        return str(exc)
    return None


# ---- references --------------------------------------------------------------------------------------------
REF_SINUSOID, REF_P2P = 1, 2


def _ref_params(reference: Reference) -> np.ndarray:
    """[kind, n, ...] of a compilable reference; ConfigError otherwise."""
    n = reference.n
    if type(reference) is Sinusoid:  # + amplitude omega^k (k = 0..4) as Sinusoid.derivatives computes them
        return np.concatenate([[REF_SINUSOID, n], reference.amplitude, reference.omega, reference.phase,
                               reference.offset, *(reference.amplitude * reference.omega**k for k in range(5))])
    if type(reference) is PointToPoint:  # + T^k (k = 1..4) as PointToPoint.derivatives computes them
        if reference.degree != 5:
            raise ConfigError(f"reference PointToPoint of degree {reference.degree} has no compiled form (degree 5 "
                              "has)")
        T = reference.duration
        return np.concatenate([[REF_P2P, n, reference.t0, T], reference.q_start, reference.q_end,
                               [T**k for k in range(1, 5)]])
    raise ConfigError(f"reference {type(reference).__name__} has no compiled form (Sinusoid, PointToPoint have)")


if numba is not None:
    @intrinsic
    def _ptr(typingctx, addr):
        """An int64 address as a void pointer (for numba.carray)."""
        sig = types.voidptr(addr)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], cgutils.voidptr_t)
        return sig, codegen

    @njit(cache=True, error_model="numpy", boundscheck=False, inline="always")
    def ref_eval(rp, t, out, jerk):
        """Reference at t into out (4, n): qd, qd', qd'' and (if jerk) qd'''; same arithmetic as reference.py."""
        n = int(rp[1])
        if int(rp[0]) == REF_SINUSOID:
            a, w, ph, off = rp[2:2 + n], rp[2 + n:2 + 2 * n], rp[2 + 2 * n:2 + 3 * n], rp[2 + 3 * n:2 + 4 * n]
            for i in range(n):
                arg = w[i] * t + ph[i]
                s, c = math.sin(arg), math.cos(arg)
                out[0, i] = off[i] + a[i] * s
                out[1, i] = a[i] * w[i] * c
                out[2, i] = -a[i] * w[i] ** 2 * s
                if jerk:  # Sinusoid.derivatives: sin(x + 3 pi/2) = -cos x
                    out[3, i] = a[i] * w[i] ** 3 * -c
        else:
            t0, T = rp[2], rp[3]
            q0, q1 = rp[4:4 + n], rp[4 + n:4 + 2 * n]
            s = min(max((t - t0) / T, 0.0), 1.0)
            p = 10 * s**3 - 15 * s**4 + 6 * s**5
            dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
            ddp = (60 * s - 180 * s**2 + 120 * s**3) / T**2
            inside = t0 <= t <= t0 + T
            p3 = 60 - 360 * s + 360 * s**2
            for i in range(n):
                dq = q1[i] - q0[i]
                out[0, i] = q0[i] + dq * p
                out[1, i] = dq * dp
                out[2, i] = dq * ddp
                if jerk:
                    out[3, i] = dq * p3 / T**3 if inside else 0.0

    # the quintic's coefficients and those of its derivatives, padded with zeros at the high end (which leaves
    # numpy's Horner evaluation, polyval, unchanged)
    _P5 = np.array([[0.0, 0.0, 0.0, 10.0, -15.0, 6.0], [0.0, 0.0, 30.0, -60.0, 30.0, 0.0],
                    [0.0, 60.0, -180.0, 120.0, 0.0, 0.0], [60.0, -360.0, 360.0, 0.0, 0.0, 0.0],
                    [-360.0, 720.0, 0.0, 0.0, 0.0, 0.0]])

    @njit(cache=True, error_model="numpy", boundscheck=False, inline="always")
    def ref_eval_order4(rp, t, out):
        """Reference at t into out (5, n), qd .. qd'''', with the arithmetic of Reference.sample(t, 4) (that is
        Sinusoid.derivatives and PointToPoint.derivatives, degree 5, whose rows 0-2 round differently from
        __call__'s); the powers omega^k, T^k come precomputed (_ref_params)."""
        n = int(rp[1])
        if int(rp[0]) == REF_SINUSOID:
            w, ph, off = rp[2 + n:2 + 2 * n], rp[2 + 2 * n:2 + 3 * n], rp[2 + 3 * n:2 + 4 * n]
            aw = rp[2 + 4 * n:2 + 9 * n]  # (5, n) row-major (no reshape: numba's is a call, ~20 ns)
            for i in range(n):
                arg = w[i] * t + ph[i]
                s, c = math.sin(arg), math.cos(arg)
                out[0, i] = off[i] + aw[i] * s
                out[1, i] = 0.0 + aw[n + i] * c
                out[2, i] = 0.0 + aw[2 * n + i] * -s
                out[3, i] = 0.0 + aw[3 * n + i] * -c
                out[4, i] = 0.0 + aw[4 * n + i] * s
        else:
            t0, T = rp[2], rp[3]
            q0, q1 = rp[4:4 + n], rp[4 + n:4 + 2 * n]
            inside = t0 <= t <= t0 + T
            s = min(max((t - t0) / T, 0.0), 1.0)
            for k in range(5):
                c0 = _P5[k, 5] + s * 0
                for i in range(4, -1, -1):
                    c0 = _P5[k, i] + c0 * s
                for i in range(n):
                    dq = q1[i] - q0[i]
                    if k == 0:
                        out[0, i] = q0[i] + dq * c0
                    else:  # derivatives of order > 2 are zero outside the move
                        out[k, i] = dq * c0 / rp[4 + 2 * n + k - 1] if (inside or k <= 2) else 0.0


# ---- the sim buffer ----------------------------------------------------------------------------------------------
# header words
(H_STATUS, H_K, H_J, H_ROWS, H_REC_EVERY, H_CTRL_EVERY, H_N, H_BADQACC0, H_LAST_T, H_DT_CTRL, H_REC_ADDR, H_WIDTH,
 H_PARAMS, H_STATE, H_IDX, H_REF, H_PEAK, H_U, H_SIG, H_NSIG, H_LIM, H_SCRATCH, H_SIZE, H_JERK, H_STEPS,
 H_DIST, H_WARN) = range(27)
HEADER = 32
NWARNING = len(mujoco.MjData(mujoco.MjModel.from_xml_string("<mujoco/>")).warning)  #: MuJoCo's warning kinds
UNSIZED = 1 << 31  # nominal length of MuJoCo arrays the callback indexes only at validated indices
STATUS_RUNNING, STATUS_DIVERGED = 0, 1


def _make_callback(law: Callable, layout: DataLayout):
    """A cfunc void(mjModel*, mjData*) running ``law`` on the sim buffer found through userdata.

    The cfunc is :mod:`fjr_mujoco._fast_callback` with the law and the layout's offsets filled in, written to
    the cache folder (``FJR_CACHE_DIR``, default ``~/.cache/fjr_mujoco``) under a name hashed from those values, the
    template, this module and the law's module, MuJoCo's and numba's versions, and compiled with numba's
    on-disk cache: a later process loads it instead of compiling it again (numba's cache does not follow
    changes in called functions, hence the hash).
    """
    import inspect
    from pathlib import Path

    if (layout.time % 8 or any(getattr(layout, f) % 8 for f in DataLayout.POINTERS) or layout.badqacc_number % 4
            or layout.warning % 4):
        raise LayoutError(f"mjData offsets are not aligned: {layout}")
    TIME, NUM, WARN = layout.time // 8, layout.badqacc_number // 4, layout.warning // 4
    CTRL, QFRC, UD, SENS = (getattr(layout, f) // 8 for f in DataLayout.POINTERS)
    words = max(TIME, CTRL, QFRC, UD, SENS, NUM // 2, (WARN + 2 * NWARNING) // 2) + 1
    mod, name = law.py_func.__module__, law.py_func.__name__
    src = (Path(__file__).parent / "_fast_callback.py").read_text()  # read, never imported: cfuncs compile eagerly
    lines = []
    for line in src.splitlines():
        if line.endswith("# @LAW"):
            line = f"from {mod} import {name} as law  # @LAW"
        elif line.endswith("# @LAYOUT"):
            line = (f"TIME, NUM, CTRL, QFRC, UD, SENS, WORDS, WARN, NW = {TIME}, {NUM}, {CTRL}, {QFRC}, {UD}, "
                    f"{SENS}, {words}, {WARN}, {NWARNING}  # @LAYOUT")
        lines.append(line)
    text = "\n".join(lines) + "\n"
    here = Path(__file__).parent
    called = [Path(__file__), here / "fast_dynamics.py", here / "fast_baselines.py"]  # the built-in laws' code
    key = (*(f.read_text() for f in called), Path(inspect.getsourcefile(law.py_func)).read_text(), mujoco.__version__)
    return cached_module(text, f"fjr_cb_{name}", "callbacks", key).callback


def cached_module(text: str, prefix: str, subfolder: str, key: tuple[str, ...] = ()):
    """Import the generated module source ``text`` from the cache folder (``FJR_CACHE_DIR``, default
    ``~/.cache/fjr_mujoco``, then ``subfolder``), written there once (atomically) under ``prefix`` and a hash of the
    text, ``key`` (what else its compiled form depends on) and numba's version, and registered in ``sys.modules``
    under that name: numba's on-disk cache, and generated modules importing each other, find it by name."""
    import hashlib
    import importlib.util
    from pathlib import Path

    from fjr_mujoco.atomic import write_text

    h = hashlib.sha256()
    for part in (text, *key, numba.__version__):
        h.update(part.encode())
    folder = Path(os.environ.get("FJR_CACHE_DIR", Path.home() / ".cache" / "fjr_mujoco")) / subfolder
    folder.mkdir(parents=True, exist_ok=True)
    name = f"{prefix}_{h.hexdigest()[:16]}"
    path = folder / f"{name}.py"
    if not path.exists():
        write_text(path, text)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


_CALLBACKS: dict[tuple[str, DataLayout], object] = {}


def compiled_callback(kernel: Kernel, layout: DataLayout | None = None):
    """The process's cfunc for this kernel's law (compiled on first use)."""
    layout = layout or data_layout()
    key = (kernel.key, layout)
    if key not in _CALLBACKS:
        _CALLBACKS[key] = _make_callback(kernel.law, layout)
    return _CALLBACKS[key]


class installed:
    """Context manager: ``callback`` is MuJoCo's control callback inside, the previous one is restored after."""

    def __init__(self, callback):
        self.callback = callback

    def __enter__(self):
        self.previous = mujoco.get_mjcb_control()
        mujoco.set_mjcb_control(self.callback.ctypes)
        return self

    def __exit__(self, *exc):
        mujoco.set_mjcb_control(self.previous)
        return False


@dataclass
class SimBuffer:
    """One simulation's sim buffer and record array (kept alive while MuJoCo may use their addresses)."""

    buf: np.ndarray
    rec: np.ndarray
    kernel: Kernel
    n: int

    @property
    def status(self) -> int:
        return int(self.buf[H_STATUS])

    @property
    def rows(self) -> int:
        return int(self.buf[H_J])

    @property
    def steps_done(self) -> int:
        return int(self.buf[H_K])

    @property
    def last_t(self) -> float:
        return float(self.buf[H_LAST_T])

    @property
    def peak_u(self) -> np.ndarray:
        p = int(self.buf[H_PEAK])
        return self.buf[p:p + self.n].copy()

    @property
    def stop_warnings(self) -> dict[str, int]:
        """MuJoCo's warning counters (name -> count, those > 0) at the step where the callback found the run
        diverged (after that step's ``mj_step1``, where the Python loop stops): the callback copies them then."""
        if self.status != STATUS_DIVERGED:
            raise SimulationError("stop_warnings: the run did not stop on a divergence")
        w = int(self.buf[H_WARN])
        return counts_by_name(self.buf[w:w + NWARNING].astype(np.int64))

    def attach(self, d: mujoco.MjData) -> None:
        """Point d's userdata at this buffer (the callback then runs this simulation)."""
        ud = d.userdata.view(np.int64)
        ud[1] = self.buf.ctypes.data
        ud[0] = MAGIC


def _dist_params(disturbance, n: int) -> np.ndarray:
    """[present, has_cos, has_bias, has_sin, a (n), c (n), s (n), w (n), ph (n)] for f1 then f2."""
    out = []
    for name in ("f1", "f2"):
        f = getattr(disturbance, name) if disturbance is not None else None
        if f is None:
            out.append(np.zeros(4 + 5 * n))
            continue
        arrs = [np.broadcast_to(np.asarray(v, dtype=float), (n,)) for v in (f.a, f.c, f.s, f.w, f.ph)]
        out.append(np.concatenate([[1.0, float(np.any(f.a)), float(np.any(f.c)), float(np.any(f.s))], *arrs]))
    return np.concatenate(out)


def make_buffer(robot: RobotModel, kernel: Kernel, reference: Reference, state: np.ndarray, *, steps: int,
                control_every: int, record_every: int, limits, badqacc0: int, disturbance=None) -> SimBuffer:
    """The sim buffer of one run, with room for every record row (steps / record_every + 1)."""
    n = robot.n
    dt = float(robot.model.opt.timestep)
    rp = _ref_params(reference)
    idx = np.concatenate([robot.sensor_q1, robot.sensor_dq1, robot.sensor_q2, robot.sensor_dq2,
                          robot.actuator_id, robot.link_dof, robot.rotor_dof]).astype(float)
    names = [nm for nm, _ in kernel.signals]
    th_at = -1.0
    if "theta_hat" in names:
        th_at = float(sum(math.prod(s) for nm, s in kernel.signals[:names.index("theta_hat")]))
    params = kernel.params if kernel.at_period is None else kernel.at_period(kernel.params, control_every * dt)
    sections = [("params", params), ("state", state), ("idx", idx), ("ref", rp), ("peak", np.zeros(n)),
                ("u", np.zeros(n)), ("sig", np.zeros(kernel.nsig)),
                ("lim", np.array([limits.angle, limits.rate, limits.torque, th_at])), ("scratch", np.zeros(9 * n)),
                ("dist", _dist_params(disturbance, n)), ("warn", np.zeros(NWARNING))]
    size = HEADER + sum(len(a) for _, a in sections)
    buf = np.zeros(size)
    at = HEADER
    for (_name, a), h in zip(sections, (H_PARAMS, H_STATE, H_IDX, H_REF, H_PEAK, H_U, H_SIG, H_LIM, H_SCRATCH,
                                         H_DIST, H_WARN), strict=True):
        buf[h] = at
        buf[at:at + len(a)] = a
        at += len(a)
    if kernel.nstate != len(state):
        raise ConfigError(f"kernel {kernel.key}: state has {len(state)} values, expected {kernel.nstate}")
    rows = (steps + record_every - 1) // record_every + 1
    width = 1 + 8 * n + kernel.nsig
    rec = np.empty((rows, width))  # rows are read only once written (outcome keeps the first H_J of them)
    buf[[H_STATUS, H_K, H_J, H_ROWS, H_REC_EVERY, H_CTRL_EVERY, H_N, H_BADQACC0, H_LAST_T, H_DT_CTRL, H_WIDTH,
         H_NSIG, H_SIZE, H_JERK, H_STEPS]] = [STATUS_RUNNING, 0, 0, rows, record_every, control_every, n, badqacc0,
                                               np.nan, control_every * dt, width, kernel.nsig, size,
                                               2.0 if kernel.needs_snap else float(kernel.needs_jerk), steps]
    buf[H_REC_ADDR] = float(rec.ctypes.data)
    if int(buf[H_REC_ADDR]) != rec.ctypes.data or int(buf[H_SIZE]) != size:
        raise LayoutError("record address not representable in the sim buffer")
    return SimBuffer(buf, rec, kernel, n)


def reset_state(robot: RobotModel, controller: Controller, reference: Reference, kernel: Kernel,
                d: mujoco.MjData, scratch: mujoco.MjData | None = None) -> np.ndarray:
    """The controller's states after its own (Python) ``reset`` at d's initial state: the sensors are computed on a
    copy of d (into ``scratch`` if given), as ``mj_step1`` would, so the compiled run starts where the Python one
    does."""
    d0 = mujoco.MjData(robot.model) if scratch is None else scratch
    mujoco.mj_copyData(d0, robot.model, d)
    d0.userdata[:] = 0.0  # never run the fast callback on the probe
    mujoco.mj_forward(robot.model, d0)
    s = d0.sensordata
    meas = Measurement(s[robot.sensor_q1], s[robot.sensor_dq1], s[robot.sensor_q2], s[robot.sensor_dq2])
    t = float(d.time)
    order = int(getattr(controller, "reference_order", 2))  # what the Python loop hands the controller
    controller.reset(t, meas, reference(t) if order <= 2 else reference.sample(t, order))
    return np.asarray(kernel.pack_state(controller), dtype=float)


def split_record(sb: SimBuffer, keep: int) -> tuple[np.ndarray, dict, dict]:
    """(time, base signals, controller signals) of the first ``keep`` rows, shaped as the Python loop's."""
    from fjr_mujoco.simulate import BASE_SIGNALS
    n, rec = sb.n, sb.rec
    time = rec[:, 0]
    base = {key: rec[:, 1 + r * n:1 + (r + 1) * n] for r, key in enumerate(BASE_SIGNALS)}
    ctrl, at = {}, 1 + 8 * n
    for name, shape in sb.kernel.signals:
        size = math.prod(shape)
        ctrl[name] = rec[:, at:at + size].reshape((rec.shape[0], *shape))
        at += size
    return time, base, ctrl


def outcome(robot: RobotModel, sb: SimBuffer, warnings: dict[str, int], limits, *, interrupted: bool,
            qacc: bool):
    """The LoopOutcome of a compiled run, with the divergence record rebuilt from the row the callback stopped at;
    ``qacc``: MuJoCo flagged a bad acceleration in the step after the last one the callback saw."""
    from fjr_mujoco.simulate import LoopOutcome, _check, qacc_divergence
    time, base, ctrl = split_record(sb, sb.rows)
    keep, divergence = sb.rows, None
    if sb.status == STATUS_DIVERGED:
        j = sb.rows - 1
        meas = Measurement(base["q1"][j], base["dq1"][j], base["q2"][j], base["dq2"][j])
        signals = {k: (float(v[j]) if v.ndim == 1 else v[j]) for k, v in ctrl.items()}
        divergence = _check(float(time[j]), meas, base["u"][j], signals, limits, robot)
        if divergence is None:
            raise SimulationError("compiled loop stopped on a row that the divergence test accepts")
        keep = j + 1 if divergence.pop("finite_row") else j
    elif qacc:
        divergence = qacc_divergence(sb.last_t + float(robot.model.opt.timestep))
    # a run that stopped early is copied out (the result must not keep the whole preallocated record alive); one
    # that used its record (all rows but the spare stop row) keeps views of it
    cut = (lambda v: v[:keep].copy()) if keep < sb.rec.shape[0] - 1 else (lambda v: v[:keep])
    time = cut(time)
    base = {k: cut(v) for k, v in base.items()}
    ctrl = {k: cut(v) for k, v in ctrl.items()}
    return LoopOutcome(time, base, ctrl, keep, divergence, interrupted, sb.peak_u, warnings)


def run_loop(robot: RobotModel, controller: Controller, reference: Reference, x0, *, steps: int,
             control_every: int, record_every: int, limits, progress: Callable[[float], None] | None = None,
             chunk: int = CHUNK, disturbance=None, kernel: Kernel | None = None):
    """The compiled step loop of ``simulate(backend="compiled")``; returns a LoopOutcome. ``kernel``: the
    controller's (:func:`compiled_kernel`), built here if not given."""
    from fjr_mujoco.simulate import _initial_data
    kernel = kernel if kernel is not None else kernel_for(controller)
    m = with_userdata(robot.model)
    layout = data_layout()
    d = _initial_data(robot, x0, m)
    verify_layout(layout, d)
    callback = compiled_callback(kernel, layout)
    state = reset_state(robot.with_model(m), controller, reference, kernel, d)
    badqacc0 = int(_badqacc(d).number)
    sb = make_buffer(robot, kernel, reference, state, steps=steps, control_every=control_every,
                     record_every=record_every, limits=limits, badqacc0=badqacc0, disturbance=disturbance)
    sb.attach(d)
    interrupted = False
    saved = mujoco.MjData(m)
    with installed(callback):
        try:
            done = 0
            while done < steps:
                nstep = min(chunk, steps - done)
                if kernel.before_chunk is not None:  # before the copy: a replay of this chunk sees the same values
                    kernel.before_chunk(sb.buf, sb.steps_done, nstep)
                mujoco.mj_copyData(saved, m, d)
                buf0, k0 = sb.buf.copy(), sb.steps_done
                mujoco.mj_step(m, d, nstep=nstep)
                done += nstep
                if sb.status == STATUS_DIVERGED:  # the callback kept the warning counters of the stopping step
                    break
                if _badqacc(d).number > badqacc0:
                    _replay_to_stop(m, d, saved, sb, buf0, k0, badqacc0)
                    break
                if progress is not None:
                    progress(float(d.time))
        except KeyboardInterrupt:
            interrupted = True
    d.userdata[:USERDATA_WORDS] = 0.0  # detach: the buffer may go away
    if sb.status == STATUS_DIVERGED:
        return outcome(robot, sb, sb.stop_warnings, limits, interrupted=interrupted, qacc=False)
    return outcome(robot, sb, counts_by_name(warning_numbers(layout, d)), limits, interrupted=interrupted,
                   qacc=_badqacc(d).number > badqacc0)


def _replay_to_stop(m, d, saved, sb: SimBuffer, buf0: np.ndarray, k0: int, badqacc0: int) -> None:
    """Re-run the chunk in which the run stopped up to the step where the Python loop stops, so that MuJoCo's
    warning counters (the only state of d the Result reads) are those of the Python loop: the chunk went on
    stepping the plant after the stop. The replay is bit-identical (same data, same buffer). Needed only for a
    bad acceleration in step k (steps k0..k; MuJoCo reset the data, the callback saw no more steps): at a
    divergence the callback copies the counters itself. Diverged at step k: steps k0..k-1, then k's mj_step1
    (the Python loop breaks before mj_step2)."""
    diverged = sb.status == STATUS_DIVERGED
    k = sb.steps_done - 1
    mujoco.mj_copyData(d, m, saved)
    sb.buf[:] = buf0
    if diverged:
        if k > k0:
            mujoco.mj_step(m, d, nstep=k - k0)
        mujoco.mj_step1(m, d)
        ok = sb.status == STATUS_DIVERGED and sb.steps_done - 1 == k
    else:
        mujoco.mj_step(m, d, nstep=k - k0 + 1)
        ok = _badqacc(d).number > badqacc0 and sb.steps_done - 1 == k
    if not ok:
        raise SimulationError(f"compiled loop: replaying steps {k0}..{k} did not reproduce the stop")


def estimate_step_cost(robot: RobotModel, controller: Controller, reference: Reference, *, steps: int = 2000,
                       backend: str = "auto", initial="reference", repeats: int = 3) -> float:
    """Measured wall time per physics step [s] of this closed loop on this machine, for wall-time estimates such as
    ``fjr run --max-steps``: the marginal cost (the fastest of ``repeats`` runs of ``steps`` + 200 steps minus the
    fastest of ``repeats`` runs of 200, after a warm-up that compiles or loads the kernel), so the fixed cost of a
    run is left out; where timing noise swamps that difference (few steps on a busy machine), the longer run's
    wall time per step, an upper bound, instead. The controller is reset by each run; NaN when the loop diverges
    within the measurement."""
    from fjr_mujoco.simulate import simulate
    dt = float(robot.model.opt.timestep)
    kw = dict(backend=backend, initial=initial, record_every=max(1, steps))
    simulate(robot, controller, reference, duration=10 * dt, **kw)
    best = {}
    for n in (200, steps + 200):
        for _ in range(max(1, repeats)):
            t0 = _time.perf_counter()
            r = simulate(robot, controller, reference, duration=n * dt, **kw)
            best[n] = min(best.get(n, np.inf), _time.perf_counter() - t0)
            if r.diverged:
                return float("nan")
    marginal = (best[steps + 200] - best[200]) / steps
    return marginal if marginal > 0 else best[steps + 200] / (steps + 200)


# ---------------------------------------------------------------------------------------------------------------
# DSC
# ---------------------------------------------------------------------------------------------------------------
DSC_SIGNALS_N = ("z1", "z2", "z3", "z4", "x3_star", "x4_star", "x3_bar", "x4_bar", "rho1", "rho2")
DSC_SIGNALS_1 = ("omega1", "omega2", "theta_hat")
_DSC_KNOWN_OPTIONS = ("filter_init", "theta_bounds", "law", "link_weight")

if numba is not None:
    @njit(cache=True, inline="always")
    def _dot(a, b):
        """Sum of a_i b_i in index order."""
        out = 0.0
        for i in range(a.size):
            out += a[i] * b[i]
        return out

    @njit(cache=True, inline="always")
    def phi_eval(c, q, v):
        """PolynomialBounds: c = (const, q2, sin2, v2, v4); same arithmetic as PolynomialBounds.__call__."""
        out = c[0]
        if c[1] != 0.0:
            out += c[1] * _dot(q, q)
        if c[2] != 0.0:
            ss = 0.0
            for i in range(q.size):
                s = math.sin(q[i])
                ss += s * s
            out += c[2] * ss
        if c[3] != 0.0 or c[4] != 0.0:
            vv = _dot(v, v)
            out += c[3] * vv + c[4] * vv * vv
        return out

    @njit(cache=True, inline="always")
    def dsc_law(t, meas, ref, p, st, u, sig, dt):
        """DSC (dsc.py: compute then advance), element by element in the reference's order of operations, with no
        temporary arrays. p: c1, c2, c3, delta1, k_omega1, k_u, tau3, tau4, eps1, eps2, gamma, sigma, bounded, lo,
        hi, phi0[5], phi1[5], phi2[5], the three factors of dsc_at_period, then the law variant (dsc.py
        DSCOptions.law): scaled, feedforward, frozen theta-hat (dsc_nonadaptive) flags and the link weight W (n);
        st: x3bar (n), x4bar (n), theta_hat;
        sig: z1, z2, z3, z4, x3*, x4*, x3bar, x4bar, rho1, rho2 (n each), omega1, omega2, theta_hat."""
        n = meas.shape[1]
        q1, dq1, q2, dq2 = meas[0], meas[1], meas[2], meas[3]
        c1, c2, c3, delta1, k_omega1, k_u, tau3, _tau4, eps1, eps2, gamma, sigma = (
            p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11])
        th = st[2 * n]
        omega1 = (phi_eval(p[15:20], q1, dq1) + phi_eval(p[20:25], q1, dq1)) / delta1 + k_omega1
        g1 = c2 + 0.5 + omega1 * th
        ee = 0.0
        for i in range(n):
            e = q1[i] - q2[i]
            ee += e * e
        omega2 = ee / (2 * eps1) + phi_eval(p[25:30], q2, dq2) / (2 * eps2)
        gu = k_u + omega2 * th
        z2z2 = 0.0
        z4z4 = 0.0
        a3, a4, decay = p[30], p[31], p[32]  # exp(-dt/tau3), exp(-dt/tau4), exp(-sigma dt): dsc_at_period
        scaled, feedforward, frozen = p[33] != 0.0, p[34] != 0.0, p[35] != 0.0
        for i in range(n):
            x3bar, x4bar = st[i], st[n + i]
            z1 = q1[i] - ref[0, i]
            z2 = (dq1[i] - ref[1, i]) + (c1 + 1) * z1
            x3s = -g1 * z2
            if scaled:  # same order of operations as DSCController._first_stage
                x3s = p[36 + i] * x3s
            if feedforward:
                x3s = x3s + q1[i]
            rho1 = x3bar - x3s
            z3 = q2[i] - x3bar
            x4s = -(1.5 + c3) * z3 - rho1 / tau3
            rho2 = x4bar - x4s
            z4 = dq2[i] - x4bar
            u[i] = -gu * z4
            z2z2 += z2 * z2
            z4z4 += z4 * z4
            sig[i] = z1
            sig[n + i] = z2
            sig[2 * n + i] = z3
            sig[3 * n + i] = z4
            sig[4 * n + i] = x3s
            sig[5 * n + i] = x4s
            sig[6 * n + i] = x3bar
            sig[7 * n + i] = x4bar
            sig[8 * n + i] = rho1
            sig[9 * n + i] = rho2
            st[i] = x3s + (x3bar - x3s) * a3  # advance: exact under the zero-order hold
            st[n + i] = x4s + (x4bar - x4s) * a4
        lam = gamma * (omega1 * z2z2 + omega2 * z4z4)
        sig[10 * n] = omega1
        sig[10 * n + 1] = omega2
        sig[10 * n + 2] = th
        if not frozen:  # dsc_nonadaptive keeps theta-hat at theta-hat(0)
            th = th * decay + lam * (1 - decay) / sigma
            if p[12] != 0.0:
                th = min(max(th, p[13]), p[14])
        st[2 * n] = th


def dsc_at_period(p: np.ndarray, dt: float) -> np.ndarray:
    """The DSC parameters with the zero-order-hold factors of the control period dt [s] appended, computed with
    numpy's exp exactly as DSCController.advance computes them every period."""
    tau3, tau4, sigma = p[6], p[7], p[11]
    return np.concatenate([p[:30], [np.exp(-dt / tau3), np.exp(-dt / tau4), np.exp(-sigma * dt)], p[30:]])


def _poly(phi, which: str, who: str) -> list[float]:
    from fjr_mujoco.bounds import PolynomialBounds
    if type(phi) is not PolynomialBounds:
        raise ConfigError(f"{who}: {which} is a {type(phi).__name__}; only PolynomialBounds have a compiled form")
    return [phi.const, phi.q2, phi.sin2, phi.v2, phi.v4]


def _check_options(options, known: tuple[str, ...], who: str) -> None:
    """Refuse options the compiled law does not implement: any field beyond ``known`` that is not at its default
    (the defaults are the printed law, which is what the kernel computes)."""
    default = type(options)()
    extra = [f.name for f in fields(options) if f.name not in known
             and getattr(options, f.name) != getattr(default, f.name)]
    if extra:
        raise ConfigError(f"{who}: option(s) {', '.join(f'{k}={getattr(options, k)!r}' for k in extra)} have no "
                          "compiled form")


def dsc_kernel(c) -> Kernel:
    from fjr_mujoco.controllers.dsc import DSCOptions
    if type(c.options) is not DSCOptions:
        raise ConfigError(f"dsc: options of type {type(c.options).__name__} have no compiled form")
    _check_options(c.options, _DSC_KNOWN_OPTIONS, "dsc")
    g, b = c.gains, c.bounds
    tb = c.options.theta_bounds
    n = c.n
    opt = c.options
    weight = np.broadcast_to(np.asarray(c._link_weight if opt.scaled else 1.0, dtype=float), (n,))
    from fjr_mujoco.controllers.dsc_nonadaptive import DSCNonadaptiveController
    frozen = isinstance(c, DSCNonadaptiveController)  # theta-hat held at theta-hat(0)
    p = np.array([g.c1, g.c2, g.c3, g.delta1, c._k_omega1, c._k_u, g.tau3, g.tau4, g.eps1, g.eps2, g.gamma, g.sigma,
                  1.0 if tb is not None else 0.0, *(tb if tb is not None else (0.0, 0.0)),
                  *_poly(b.phi0, "phi0", "dsc"), *_poly(b.phi1, "phi1", "dsc"), *_poly(b.phi2, "phi2", "dsc"),
                  float(opt.scaled), float(opt.feedforward), float(frozen), *weight])
    return Kernel("dsc", dsc_law, p, 2 * n + 1,
                  lambda ctl: np.concatenate([ctl.x3bar, ctl.x4bar, [ctl.theta_hat]]),
                  tuple((nm, (n,)) for nm in DSC_SIGNALS_N) + tuple((nm, ()) for nm in DSC_SIGNALS_1),
                  at_period=dsc_at_period)


# ---------------------------------------------------------------------------------------------------------------
# backstepping (Theorem 1): CasADi's graph of the pieces (fjr_mujoco._bs_numba), then BacksteppingLaw.evaluate
# ---------------------------------------------------------------------------------------------------------------
_BS_PIECES = ("z1", "z2", "omega1", "x3s", "dx3s_dth", "psi1", "psi2", "Psi2", "z3", "x4s", "dx4s_dth", "J4_x2",
              "A3", "Phi")  # what _bs_finish reads: the only outputs of the compiled graph (fjr_mujoco._bs_numba)
_BS_LAWS = ("corrected", "printed", "knownB")
_BS_KNOWN_OPTIONS = ("cancel_a2", "theta_bounds", "rotor_inertia", "x3_law", "link_weight")
BS_SIGNALS = (("z1", 1), ("z2", 1), ("z3", 1), ("z4", 1), ("x3_star", 1), ("x4_star", 1), ("theta_hat", 0),
              ("omega1", 0), ("omega2", 0), ("psi1", 0), ("psi2", 0), ("psi3", 0), ("psi4", 0), ("Psi", 0))
_BS_G = 16  # generated scalar parameters (tools/gen_backstepping.PARAMS); the n link weights follow them
_BS_K = 13 + len(_BS_PIECES)  # kernel scalars (c4 .. hi, phi2[5]) and the piece offsets, after the generated ones

if numba is not None:
    @njit(cache=True, inline="always")
    def _bs_finish(flat, meas, p, st, u, sig, dt):
        """BacksteppingLaw.evaluate on the generated outputs ``flat`` (an array), then BacksteppingController.advance,
        element by element in the reference's order of operations, with no temporary arrays.
        p: generated parameters [0:16 + n] (ff at 15, the link weights after it), then from b = 16 + n: c4, eps1,
        eps2, b2, law (0 corrected, 1 printed, 2 knownB), bounded, lo, hi, phi2[5] (b + 8: b + 13), offsets of the
        pieces in flat (b + 13: b + 27), B (n) for knownB, room for flat."""
        n = meas.shape[1]
        x1, x3, x4 = meas[0], meas[2], meas[3]
        b = _BS_G + n
        o = p[b + 13:b + 27]
        z1_, z2_, om1_, x3s_, dx3_, psi1_, psi2_, Psi2_, z3_, x4s_, dx4_, J4_, A3_, Phi_ = (
            int(o[0]), int(o[1]), int(o[2]), int(o[3]), int(o[4]), int(o[5]), int(o[6]), int(o[7]), int(o[8]),
            int(o[9]), int(o[10]), int(o[11]), int(o[12]), int(o[13]))
        c4, eps1, eps2, b2, law = p[b], p[b + 1], p[b + 2], p[b + 3], int(p[b + 4])
        gamma, sigma, nu, ff = p[5], p[6], p[7], p[15]
        th = st[0]
        ee = 0.0
        dd = 0.0
        z4z4 = 0.0
        cross = 0.0
        for i in range(n):
            e = x1[i] - x3[i]
            ee += e * e
            d = x3[i] - x1[i] if ff != 0.0 else x3[i]  # |x3 - ff x1|^2 of Lemma 2 (evaluate's d3)
            dd += d * d
            z4 = x4[i] - flat[x4s_ + i]
            z4z4 += z4 * z4
            cross += flat[z3_ + i] * flat[dx3_ + i]
        j4 = 0.0
        for i in range(n * n):
            j4 += flat[J4_ + i] ** 2
        psi3 = b2**2 * j4 * (dd + flat[Phi_]) / (2 * nu)
        omega2 = ee / (2 * eps1) + phi_eval(p[b + 8:b + 13], x3, x4) / (2 * eps2) + psi3
        Psi = flat[Psi2_] + gamma * omega2 * z4z4
        thdot = Psi - sigma * th
        ww = 0.0
        aa = 0.0
        for i in range(n):
            w = flat[A3_ + i] + flat[dx4_ + i] * thdot
            ww += w * w
            aa += flat[A3_ + i] * flat[A3_ + i]
        psi4 = 0.0
        if law == 0:
            psi4 = b2**2 * ww / (2 * nu)
            g = -(c4 + 0.5 + psi4 + omega2 * th - gamma * omega2 * cross)
            for i in range(n):
                u[i] = g * (x4[i] - flat[x4s_ + i])
        elif law == 2:
            g = -(c4 + 0.5 + omega2 * th - gamma * omega2 * cross)
            for i in range(n):
                u[i] = g * (x4[i] - flat[x4s_ + i]) + p[b + 27 + i] * (flat[A3_ + i] + flat[dx4_ + i] * thdot)
        else:
            psi4 = b2**2 * aa / (2 * nu)
            psi3bar = psi3 - gamma * psi3 * cross
            g = -(c4 + 0.5 + psi3bar + omega2 * th)
            for i in range(n):
                u[i] = g * (x4[i] - flat[x4s_ + i]) - flat[dx4_ + i] * thdot
        for i in range(n):
            sig[i] = flat[z1_ + i]
            sig[n + i] = flat[z2_ + i]
            sig[2 * n + i] = flat[z3_ + i]
            sig[3 * n + i] = x4[i] - flat[x4s_ + i]
            sig[4 * n + i] = flat[x3s_ + i]
            sig[5 * n + i] = flat[x4s_ + i]
        sig[6 * n] = th
        sig[6 * n + 1] = flat[om1_]
        sig[6 * n + 2] = omega2
        sig[6 * n + 3] = flat[psi1_]
        sig[6 * n + 4] = flat[psi2_]
        sig[6 * n + 5] = psi3
        sig[6 * n + 6] = psi4
        sig[6 * n + 7] = Psi
        decay = np.exp(-sigma * dt)
        th = th * decay + Psi * (1 - decay) / sigma
        if p[b + 5] != 0.0:
            th = min(max(th, p[b + 6]), p[b + 7])
        st[0] = th


def backstepping_kernel(c) -> Kernel:
    """Every law (corrected, printed, knownB) and option (cancel_a2, theta_bounds, x3_law, link_weight) of
    BacksteppingController, for any n: the pieces from CasADi's graph written out as numba code
    (:mod:`fjr_mujoco._bs_numba`; bit for bit what the Python path evaluates with backend "casadi", n > 3 by
    default), finished by :func:`_bs_finish`. Where the Python path evaluates the sympy code (n <= 3 by default)
    the two differ in rounding only (the same expressions, summed in other orders): ``tests/test_fastpath.py``
    bounds it. CasADi's graph, not the sympy code, because it is cheaper compiled: three_link 322 against 448 ns a
    call with the same outputs, 226 ns since the graph computes only the pieces read here, A2 and A3 as directional
    derivatives (this machine)."""
    from fjr_mujoco import _bs_numba
    from fjr_mujoco.controllers.backstepping import BacksteppingOptions
    law = c.law
    if type(c.options) is not BacksteppingOptions:
        raise ConfigError(f"backstepping: options of type {type(c.options).__name__} have no compiled form")
    _check_options(c.options, _BS_KNOWN_OPTIONS, "backstepping")
    if law.law not in _BS_LAWS:
        raise ConfigError(f"backstepping: law {law.law!r} has no compiled form (compiled: {_BS_LAWS})")
    n = c.n
    at, offsets = 0, {}
    for name, size in _bs_numba.layout(n):
        offsets[name] = at
        at += size
    g = c.gains
    tb = c.options.theta_bounds
    kernel = [g.c4, g.eps1, g.eps2, law.constants.b2, float(_BS_LAWS.index(law.law)),
              1.0 if tb is not None else 0.0, *(tb if tb is not None else (0.0, 0.0)),
              *_poly(law.bounds.phi2, "phi2", "backstepping"), *(float(offsets[k]) for k in _BS_PIECES)]
    flat0 = _BS_G + n + _BS_K + n
    nx = 8 * n + 1 + _BS_G + n  # CasADi's packed input (x1 .. r3, theta-hat, parameters)
    x_in = [*np.zeros(8 * n + 1), *law._p]  # its parameters filled once
    p = np.array([*law._p, *kernel, *(law.B if law.B is not None else np.zeros(n)), *np.zeros(at), *x_in],
                 dtype=float)  # + room for flat and for CasADi's input
    _poly(law.bounds.phi0, "phi0", "backstepping")
    _poly(law.bounds.phi1, "phi1", "backstepping")
    if len(law._p) != _BS_G + n or len(_bs_numba.params(n)) != _BS_G + n or len(kernel) != _BS_K \
            or p.size != flat0 + at + nx:
        raise ConfigError("backstepping: generated parameter vector has an unexpected length")
    fn, key = _bs_numba.module(n, (flat0, at, flat0 + at)).bs_law, f"backstepping_casadi{n}"
    return Kernel(key, fn, p, 1, lambda ctl: np.array([ctl.theta_hat]),
                  tuple((nm, (n,) if k else ()) for nm, k in BS_SIGNALS), needs_jerk=True)


def _register_builtin() -> None:
    from fjr_mujoco.controllers.backstepping import BacksteppingController
    from fjr_mujoco.controllers.dsc import DSCController
    from fjr_mujoco.controllers.dsc_nonadaptive import DSCNonadaptiveController
    register_kernel(DSCNonadaptiveController, dsc_kernel)
    from fjr_mujoco.controllers.nonideal import NonIdealController
    register_kernel(DSCController, dsc_kernel)
    register_kernel(BacksteppingController, backstepping_kernel)
    from fjr_mujoco.fast_nonideal import nonideal_kernel
    register_kernel(NonIdealController, nonideal_kernel)
    from fjr_mujoco.fast_baselines import builders
    for cls, builder in builders().items():  # the model-based baselines
        register_kernel(cls, builder)


_register_builtin()
