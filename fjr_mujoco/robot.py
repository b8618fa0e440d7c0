"""Robot model: an MJCF flexible-joint robot, its joint index and validation.

Convention (``models/README.md``): every flexible joint ``<j>`` is a link hinge ``<j>`` coupled by a fixed
tendon ``<j>_spring`` (coefficients +1 on ``<j>``, -1 on ``<j>_rotor``, ``stiffness`` = K, zero spring length)
to a co-axial rotor hinge ``<j>_rotor`` that carries the rotor inertia as ``armature``; a motor ``<j>_motor``
acts on ``<j>_rotor`` only; sensors ``<j>_pos``, ``<j>_vel``, ``<j>_rotor_pos``, ``<j>_rotor_vel``.
"""

from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from fjr_mujoco.errors import ConfigError, ConventionError, ModelError, ModelNotFoundError
from fjr_mujoco.resources import shipped

ROTOR_SUFFIX = "_rotor"
_AXIS_TOL = 1e-6

#: Folder holding the shipped models (``models/<robot>/scene.xml``); ``FJR_MODELS_DIR`` overrides it.
MODELS_DIR = Path(os.environ.get("FJR_MODELS_DIR") or shipped("models"))


def available_models() -> list[str]:
    """Names of the shipped models (folders of ``MODELS_DIR`` holding a ``scene.xml``)."""
    if not MODELS_DIR.is_dir():
        return []
    return sorted(p.parent.name for p in MODELS_DIR.glob("*/scene.xml"))


def resolve_model_path(name_or_path: str | os.PathLike[str]) -> Path:
    """Map a model name under ``models/`` or a path to an MJCF file to an existing file path."""
    p = Path(name_or_path)
    if p.is_file():
        return p.resolve()
    if p.is_dir() and (p / "scene.xml").is_file():
        return (p / "scene.xml").resolve()
    candidate = MODELS_DIR / str(name_or_path) / "scene.xml"
    if candidate.is_file():
        return candidate.resolve()
    raise ModelNotFoundError(
        f"model '{name_or_path}' is neither an MJCF file nor a model under {MODELS_DIR}; "
        f"available models: {', '.join(available_models()) or '(none)'}"
    )


def _name(model: mujoco.MjModel, obj: mujoco.mjtObj, i: int) -> str:
    return mujoco.mj_id2name(model, obj, i) or ""


@dataclass(frozen=True)
class RobotModel:
    """A compiled flexible-joint robot and the index of its n flexible joints, in kinematic order.

    Index arrays have shape (n,). ``model`` holds the constants; a simulation makes its own ``MjData``.
    """

    path: Path | None
    model: mujoco.MjModel
    joint_names: tuple[str, ...]
    link_qpos: np.ndarray
    link_dof: np.ndarray
    rotor_qpos: np.ndarray
    rotor_dof: np.ndarray
    tendon_id: np.ndarray
    actuator_id: np.ndarray
    sensor_q1: np.ndarray
    sensor_dq1: np.ndarray
    sensor_q2: np.ndarray
    sensor_dq2: np.ndarray
    link_body: np.ndarray = field(repr=False)

    @property
    def n(self) -> int:
        """Number of flexible joints."""
        return len(self.joint_names)

    @property
    def source(self) -> str:
        return str(self.path) if self.path is not None else "<string>"

    # --- drive parameters, read from the compiled model (so perturbed copies report their own values) ---
    @property
    def stiffness(self) -> np.ndarray:
        """(n,) joint stiffness K [N m/rad]."""
        return self.model.tendon_stiffness[self.tendon_id].copy()

    @property
    def rotor_inertia(self) -> np.ndarray:
        """(n,) rotor inertia about its axis, armature plus rotor-body inertia [kg m^2]."""
        d = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, d)
        full = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, d, full)
        return full[self.rotor_dof, self.rotor_dof].copy()

    @property
    def motor_damping(self) -> np.ndarray:
        """(n,) viscous damping on the rotor joints [N m s/rad]."""
        return self.model.dof_damping[self.rotor_dof].copy()

    def with_model(self, model: mujoco.MjModel) -> RobotModel:
        """The same joint index on another compiled model of identical structure (a perturbed copy)."""
        if model.nq != self.model.nq or model.nu != self.model.nu or model.nsensordata != self.model.nsensordata:
            raise ModelError(f"{self.source}: perturbed model has a different structure than the original")
        return RobotModel(**{**self.__dict__, "model": model})

    def with_timestep(self, dt: float) -> RobotModel:
        """A copy whose physics time step is ``dt`` [s] (the original is untouched)."""
        if not (np.isfinite(dt) and dt > 0):
            raise ModelError(f"{self.source}: time step must be > 0 s, got {dt}")
        m = copy.deepcopy(self.model)
        m.opt.timestep = float(dt)
        return self.with_model(m)

    @property
    def torque_limit(self) -> np.ndarray:
        """(n,) rated motor torque [N m] that MuJoCo clamps the applied torque (``actuator_force``) to: the
        smaller of the motor's ``forcerange`` (when ``forcelimited``) and ``ctrlrange`` (when ``ctrllimited``; the
        motors have gear 1, so torque = ctrl), as min(-lo, hi); inf where the motor has no limit."""
        m = self.model
        a = self.actuator_id
        out = np.full(self.n, np.inf)
        for lim, rng in ((m.actuator_forcelimited[a], m.actuator_forcerange[a]),
                         (m.actuator_ctrllimited[a], m.actuator_ctrlrange[a])):
            on = np.asarray(lim, dtype=bool)
            out[on] = np.minimum(out[on], np.minimum(-rng[on, 0], rng[on, 1]))
        return out

    def with_torque_limit(self, limit) -> RobotModel:
        """A copy whose motors are clamped by MuJoCo to |torque| <= ``limit`` (scalar or (n,) [N m]; inf: no
        limit): ``actuator_forcerange`` = (-limit, limit) with ``forcelimited`` on, ``ctrllimited`` off (so a limit
        in the file's ctrlrange does not clamp twice). The original is untouched."""
        lim = np.broadcast_to(np.asarray(limit, dtype=float), (self.n,))
        if np.any(np.isnan(lim)) or np.any(lim <= 0):
            raise ConfigError(f"{self.source}: torque limits must be > 0 N m (inf: none), got {lim.tolist()}")
        m = copy.deepcopy(self.model)
        for i, a in enumerate(self.actuator_id):
            m.actuator_ctrllimited[a] = 0
            finite = bool(np.isfinite(lim[i]))
            m.actuator_forcelimited[a] = 1 if finite else 0
            m.actuator_forcerange[a] = (-lim[i], lim[i]) if finite else (0.0, 0.0)
        return self.with_model(m)

    def with_actuator_delay(self, delay: float, *, buffer: float = 0.0) -> RobotModel:
        """A copy recompiled from its MJCF file whose motors apply ``ctrl`` ``delay`` seconds late (MuJoCo's
        actuator ``delay`` with a history buffer of ceil(max(delay, buffer) / dt) + 2 samples, zero-order
        interpolation; MuJoCo needs at least delay / dt samples and applies a wrong, earlier command with fewer: the
        buffer lets a perturbation raise ``actuator_delay`` of the compiled model up to ``buffer``), at
        this model's time step and torque limits. Other edits of the compiled model are not carried over: the
        model must be as loaded, apart from its time step and limits (a paper case or a perturbed model is
        refused by the run builder)."""
        if not (math.isfinite(delay) and delay >= 0) or not (math.isfinite(buffer) and buffer >= 0):
            raise ConfigError(f"{self.source}: actuator delay and its buffer must be >= 0 s and finite, got {delay}, "
                              f"{buffer}")
        if self.path is None:
            raise ConfigError("an actuator delay needs a model loaded from a file (it is recompiled from it)")
        spec = mujoco.MjSpec.from_file(str(self.path))
        m = self.model
        dt = float(m.opt.timestep)
        spec.option.timestep = dt
        for act in spec.actuators:
            a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, act.name)
            if a < 0:
                raise ConfigError(f"{self.source}: actuator '{act.name}' of the file is not in the compiled model")
            act.ctrllimited = int(m.actuator_ctrllimited[a])
            act.ctrlrange = m.actuator_ctrlrange[a].copy()
            act.forcelimited = int(m.actuator_forcelimited[a])
            act.forcerange = m.actuator_forcerange[a].copy()
            if delay > 0:
                act.delay = float(delay)
            if max(delay, buffer) > 0:
                act.nsample = int(math.ceil(max(delay, buffer) / dt - 1e-9)) + 2
        return index_robot(_compile_with_userdata(spec), self.path)

    @property
    def control_rate(self) -> float | None:
        """The arm's published control rate [Hz] stored in the model as ``<custom><numeric name="control_rate"
        data="HZ"/></custom>``, or None when the model gives none."""
        k = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_NUMERIC, "control_rate")
        if k < 0:
            return None
        rate = float(self.model.numeric_data[self.model.numeric_adr[k]])
        if not (np.isfinite(rate) and rate > 0):
            raise ModelError(f"{self.source}: custom numeric 'control_rate' must be > 0 Hz, got {rate}")
        return rate

    def keyframe_link_angles(self, name: str = "home") -> np.ndarray | None:
        """(n,) link angles [rad] of the model's keyframe ``name``, or None when it has no such keyframe."""
        k = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_KEY, name)
        return None if k < 0 else np.asarray(self.model.key_qpos[k][self.link_qpos], dtype=float)

    def link_mass_matrix(self, q1: np.ndarray) -> np.ndarray:
        """(n, n) link-side mass matrix M(q1) from MuJoCo (rotors at q2 = q1, rotor armature excluded)."""
        d = mujoco.MjData(self.model)
        d.qpos[self.link_qpos] = q1
        d.qpos[self.rotor_qpos] = q1
        mujoco.mj_forward(self.model, d)
        full = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, d, full)
        return full[np.ix_(self.link_dof, self.link_dof)]

    def fastest_mode(self) -> float:
        """Estimate of the fastest spring mode omega = max_i sqrt(K_i (1/J_i + 1/M_ii(q0))) [rad/s]."""
        m_diag = np.diag(self.link_mass_matrix(np.zeros(self.n)))
        return float(np.max(np.sqrt(self.stiffness * (1.0 / self.rotor_inertia + 1.0 / m_diag))))

    def linearised_fastest_mode(self, q1: np.ndarray) -> float:
        """Fastest mode [rad/s] of the springs linearised at link angles q1 (n,) [rad], rotors at q2 = q1: the
        largest sqrt(lambda) of K v = lambda M v with the full mass matrix M (links and rotors). It can be far above
        :meth:`fastest_mode` when the wrist links' inertia matrix has a small eigenvalue (panda_flex: 6.5e3 against
        1.1e3 rad/s)."""
        qpos = self.model.qpos0.copy()
        qpos[self.link_qpos] = q1
        qpos[self.rotor_qpos] = q1
        return spring_mode_max(self.model, qpos)

    def ranges(self) -> np.ndarray:
        """(n, 2) link joint ranges [rad]; rows of unlimited joints are (-inf, inf)."""
        jid = self.model.dof_jntid[self.link_dof]
        out = self.model.jnt_range[jid].astype(float).copy()
        out[self.model.jnt_limited[jid] == 0] = (-np.inf, np.inf)
        return out

    def home_or_midpoints(self) -> tuple[np.ndarray, str]:
        """(n,) link angles [rad] to centre a run on, and where they come from: the keyframe ``home`` when the model
        has it, else the midpoints of the joint ranges (0 for an unlimited joint). q = 0 can lie outside the ranges
        (Panda joint 4 is in [-3.07, -0.07] rad)."""
        home = self.keyframe_link_angles("home")
        if home is not None:
            return home, "the model's keyframe 'home'"
        r = self.ranges()
        limited = np.isfinite(r).all(axis=1)
        mid = np.zeros(self.n)
        mid[limited] = r[limited].mean(axis=1)
        if not limited.any():
            return mid, "q = 0 (the model has no keyframe 'home' and no joint ranges)"
        return mid, "the joint-range midpoints (the model has no keyframe 'home'; 0 for unlimited joints)"

    def check_in_ranges(self, q_lo: np.ndarray, q_hi: np.ndarray, *, what: str = "the reference") -> None:
        """Raise ConfigError when [q_lo_i, q_hi_i] (n,) [rad], the span ``what`` visits, leaves joint i's range,
        naming the joint, the span and the range."""
        r = self.ranges()
        lo, hi = np.asarray(q_lo, dtype=float), np.asarray(q_hi, dtype=float)
        for i, name in enumerate(self.joint_names):
            if lo[i] < r[i, 0] - 1e-12 or hi[i] > r[i, 1] + 1e-12:
                raise ConfigError(
                    f"{self.source}: {what} leaves the range of joint '{name}': it visits [{lo[i]:.4g}, {hi[i]:.4g}] "
                    f"rad, the range is [{r[i, 0]:.4g}, {r[i, 1]:.4g}] rad; centre it inside (e.g. on the keyframe "
                    f"'home' or the range midpoints) or reduce its amplitude")

    def check_reference_in_ranges(self, reference, t_end: float, *, samples: int = 2001) -> None:
        """Sample ``reference(t).qd`` on [0, t_end] s (``samples`` points, plus its sinusoid envelope when it has
        ``offset`` and ``amplitude``) and refuse one that leaves the joint ranges (see :meth:`check_in_ranges`)."""
        if hasattr(reference, "offset") and hasattr(reference, "amplitude"):
            off, amp = np.asarray(reference.offset, dtype=float), np.abs(np.asarray(reference.amplitude, dtype=float))
            lo, hi = off - amp, off + amp
        else:
            qs = np.array([reference(t).qd for t in np.linspace(0.0, float(t_end), int(samples))])
            lo, hi = qs.min(axis=0), qs.max(axis=0)
        self.check_in_ranges(lo, hi)


def spring_mode_max(model: mujoco.MjModel, qpos: np.ndarray) -> float:
    """Largest natural frequency [rad/s] of the model's tendon springs linearised at ``qpos`` (nq,): the largest
    sqrt(lambda) of (J^T diag(k) J) v = lambda M(qpos) v, J the tendon Jacobian, k the tendon stiffnesses, M the
    full mass matrix (armature included); fixed (joint) tendons only. Gravity's position dependence is neglected
    (it is orders of magnitude softer than joint springs)."""
    import scipy.linalg

    d = mujoco.MjData(model)
    d.qpos[:] = qpos
    mujoco.mj_forward(model, d)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, d, full)
    jac = np.zeros((model.ntendon, model.nv))
    for t in range(model.ntendon):
        if model.tendon_stiffness[t] == 0:
            continue
        for w in range(model.tendon_adr[t], model.tendon_adr[t] + model.tendon_num[t]):
            if model.wrap_type[w] != mujoco.mjtWrap.mjWRAP_JOINT:
                raise ModelError(f"spring_mode_max: tendon #{t} is not a fixed tendon; only fixed (joint) tendon "
                                 "springs are supported")
            jac[t, model.jnt_dofadr[model.wrap_objid[w]]] += model.wrap_prm[w]
    kmat = jac.T @ np.diag(model.tendon_stiffness) @ jac
    lam = scipy.linalg.eigh(kmat, full, eigvals_only=True)
    return float(np.sqrt(max(float(np.max(lam)), 0.0)))


#: Tolerance above 2 pi for the radian-range sanity check (UR URDFs write +-6.28318530718).
_TWO_PI = 2.0 * np.pi + 1e-6


def check_angle_units(spec: mujoco.MjSpec, source: str) -> list[str]:
    """Sanity check of hinge ranges against the compiler's angle unit, on an uncompiled spec (ranges as written).

    MJCF reads angles in degrees unless ``<compiler angle="radian">``. A degree model whose every limited hinge has
    a range inside [-2 pi, 2 pi] (e.g. ``range="-3 3"``) was almost surely written in radians: it is refused with
    ModelError naming the joint (its range is read as +-0.05 rad). Returns warnings (one line each) for a radian
    model whose hinge ranges exceed 2 pi in magnitude (degrees written in a radian model, or a multi-turn joint).
    """
    hinges = [j for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_HINGE
              and j.limited != mujoco.mjtLimited.mjLIMITED_FALSE and np.any(np.asarray(j.range) != 0)]
    if not hinges:
        return []
    if spec.compiler.degree:
        small = [j for j in hinges if np.max(np.abs(j.range)) <= _TWO_PI]
        if len(small) == len(hinges):
            j = small[0]
            lo, hi = (float(x) for x in j.range)
            raise ModelError(
                f"{source}: joint '{j.name}' has range=\"{lo:g} {hi:g}\" and the model reads angles in degrees "
                f"(no <compiler angle=\"radian\"/>), so it is [{np.deg2rad(lo):.4g}, {np.deg2rad(hi):.4g}] rad; "
                f"all {len(hinges)} limited hinge ranges look like radians: add <compiler angle=\"radian\"/> (or "
                f"write the ranges in degrees)")
        return []
    return [f"{source}: joint '{j.name}' has range [{j.range[0]:g}, {j.range[1]:g}] rad, wider than 2 pi in "
            f"magnitude: degrees written in a radian model (<compiler angle=\"radian\"/>)?" for j in hinges
            if np.max(np.abs(j.range)) > _TWO_PI]


#: Words of ``mjData.userdata`` the compiled fast path uses (``fjr_mujoco.compiled``); models loaded here get at
#: least that many (``<size nuserdata>``, set on the spec, not in the file; the physics does not read userdata).
USERDATA_WORDS = 2


def _compile_with_userdata(spec: mujoco.MjSpec) -> mujoco.MjModel:
    spec.nuserdata = max(int(spec.nuserdata), USERDATA_WORDS)
    return spec.compile()


def load_robot(name_or_path: str | os.PathLike[str]) -> RobotModel:
    """Load a model by name (``models/<name>/scene.xml``) or path and check the flexible-joint convention.

    The model is compiled with room for the fast path in userdata (:data:`USERDATA_WORDS`)."""
    path = resolve_model_path(name_or_path)
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception:  # any parser error: reported below as the plain loader words it
        spec = None
    model = None
    if spec is not None:
        check_angle_units(spec, str(path))  # ModelError naming the joint
        try:
            model = _compile_with_userdata(spec)
        except Exception:  # a compiler error: reported below as the plain loader words it
            model = None
    try:
        model = model if model is not None else mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:  # MuJoCo's parser / compiler errors
        msg = " ".join(str(exc).split())
        raise ModelError(f"{path}: MuJoCo could not load the model: {msg}") from None
    return index_robot(model, path)


def robot_from_xml_string(xml: str) -> RobotModel:
    """Compile an MJCF string and check the convention (for tests and generated models); with room for the fast
    path in userdata, as :func:`load_robot`."""
    try:
        model = _compile_with_userdata(mujoco.MjSpec.from_string(xml))
    except Exception:  # reported below as the plain loader words it
        model = None
    try:
        model = model if model is not None else mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise ModelError(f"<string>: MuJoCo could not load the model: {' '.join(str(exc).split())}") from None
    return index_robot(model, None)


def index_robot(model: mujoco.MjModel, path: Path | None) -> RobotModel:
    """Discover the flexible joints of a compiled model and validate the convention."""
    src = str(path) if path is not None else "<string>"
    J, T, A, S = (mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_TENDON, mujoco.mjtObj.mjOBJ_ACTUATOR,
                  mujoco.mjtObj.mjOBJ_SENSOR)
    jnames = [_name(model, J, i) for i in range(model.njnt)]
    for i, nm in enumerate(jnames):
        if not nm:
            raise ConventionError(f"{src}: joint #{i} has no name; every joint must be named")
        if model.jnt_type[i] != mujoco.mjtJoint.mjJNT_HINGE:
            kind = mujoco.mjtJoint(model.jnt_type[i]).name.removeprefix("mjJNT_").lower()
            raise ConventionError(f"{src}: joint '{nm}' is a {kind} joint; only hinge link/rotor joints are supported")
    links = [i for i, nm in enumerate(jnames) if not nm.endswith(ROTOR_SUFFIX)]
    rotors = {nm: i for i, nm in enumerate(jnames) if nm.endswith(ROTOR_SUFFIX)}
    if not links:
        raise ConventionError(f"{src}: no flexible joints found (expected link hinges '<j>' with rotors '<j>_rotor')")
    for nm in rotors:
        if nm.removesuffix(ROTOR_SUFFIX) not in jnames:
            raise ConventionError(f"{src}: rotor joint '{nm}' has no link joint '{nm.removesuffix(ROTOR_SUFFIX)}'")

    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    tnames = {_name(model, T, i): i for i in range(model.ntendon)}
    anames = {_name(model, A, i): i for i in range(model.nu)}
    snames = {_name(model, S, i): i for i in range(model.nsensor)}
    rotor_ids = set(rotors.values())

    # no actuator may act on a link joint
    for a in range(model.nu):
        if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and model.actuator_trnid[a, 0] not in rotor_ids:
            jn = jnames[model.actuator_trnid[a, 0]]
            raise ConventionError(
                f"{src}: actuator '{_name(model, A, a)}' acts on link joint '{jn}'; the motor must act on "
                f"'{jn}{ROTOR_SUFFIX}' only (the flexible joint is underactuated)"
            )

    cols: dict[str, list[int]] = {k: [] for k in
                                  ("lq", "ld", "rq", "rd", "ten", "act", "s1", "s2", "s3", "s4", "body")}
    for li in links:
        j = jnames[li]
        rn = j + ROTOR_SUFFIX
        if rn not in rotors:
            raise ConventionError(f"{src}: joint '{j}': missing rotor joint '{rn}'")
        ri = rotors[rn]
        # co-axial at qpos0
        ax_l, ax_r = data.xaxis[li], data.xaxis[ri]
        offset = data.xanchor[ri] - data.xanchor[li]
        if abs(abs(float(ax_l @ ax_r)) - 1.0) > _AXIS_TOL or np.linalg.norm(np.cross(offset, ax_l)) > _AXIS_TOL:
            raise ConventionError(f"{src}: joint '{j}': rotor joint '{rn}' is not co-axial with the link joint")
        ld, rd = int(model.jnt_dofadr[li]), int(model.jnt_dofadr[ri])
        # tendon
        tn = j + "_spring"
        if tn not in tnames:
            raise ConventionError(f"{src}: joint '{j}': missing fixed tendon '{tn}' (+1 on '{j}', -1 on '{rn}')")
        t = tnames[tn]
        adr, num = model.tendon_adr[t], model.tendon_num[t]
        wraps = {(int(model.wrap_type[k]), int(model.wrap_objid[k])): float(model.wrap_prm[k])
                 for k in range(adr, adr + num)}
        jt = int(mujoco.mjtWrap.mjWRAP_JOINT)
        if num != 2 or wraps.get((jt, li)) != 1.0 or wraps.get((jt, ri)) != -1.0:
            raise ConventionError(
                f"{src}: tendon '{tn}' must be a fixed tendon with coef +1 on '{j}' and -1 on '{rn}'"
            )
        if not model.tendon_stiffness[t] > 0:
            raise ConventionError(
                f"{src}: tendon '{tn}': stiffness must be > 0 (the joint stiffness K), got {model.tendon_stiffness[t]}"
            )
        if np.any(np.abs(model.tendon_lengthspring[t]) > 1e-12):
            raise ConventionError(
                f"{src}: tendon '{tn}': springlength must be 0 (tau_c = K (q1 - q2)), "
                f"got {model.tendon_lengthspring[t].tolist()}"
            )
        if not model.dof_armature[rd] > 0:
            raise ConventionError(
                f"{src}: rotor joint '{rn}': rotor inertia (armature) must be > 0, got {model.dof_armature[rd]}"
            )
        # motor
        an = j + "_motor"
        if an not in anames:
            raise ConventionError(f"{src}: joint '{j}': missing motor actuator '{an}' on '{rn}'")
        a = anames[an]
        if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT or model.actuator_trnid[a, 0] != ri:
            raise ConventionError(f"{src}: actuator '{an}' must act on joint '{rn}'")
        if model.actuator_gaintype[a] != mujoco.mjtGain.mjGAIN_FIXED or model.actuator_biastype[a] != 0 \
                or model.actuator_gear[a, 0] != 1.0 or model.actuator_gainprm[a, 0] != 1.0:
            raise ConventionError(f"{src}: actuator '{an}' must be a plain <motor> with gear 1 (torque = ctrl)")
        # sensors
        ids = []
        for suffix, stype, jid in (("_pos", mujoco.mjtSensor.mjSENS_JOINTPOS, li),
                                   ("_vel", mujoco.mjtSensor.mjSENS_JOINTVEL, li),
                                   ("_rotor_pos", mujoco.mjtSensor.mjSENS_JOINTPOS, ri),
                                   ("_rotor_vel", mujoco.mjtSensor.mjSENS_JOINTVEL, ri)):
            sn = j + suffix
            if sn not in snames:
                raise ConventionError(f"{src}: joint '{j}': missing sensor '{sn}'")
            s = snames[sn]
            if model.sensor_type[s] != stype or model.sensor_objid[s] != jid:
                want = "jointpos" if stype == mujoco.mjtSensor.mjSENS_JOINTPOS else "jointvel"
                raise ConventionError(f"{src}: sensor '{sn}' must be a {want} sensor of joint '{jnames[jid]}'")
            ids.append(int(model.sensor_adr[s]))
        for key, val in zip(("lq", "ld", "rq", "rd", "ten", "act", "s1", "s2", "s3", "s4", "body"),
                            (int(model.jnt_qposadr[li]), ld, int(model.jnt_qposadr[ri]), rd, t, a, *ids,
                             int(model.jnt_bodyid[li])), strict=True):
            cols[key].append(val)

    arr = {k: np.asarray(v, dtype=np.intp) for k, v in cols.items()}
    return RobotModel(
        path=path, model=model, joint_names=tuple(jnames[i] for i in links),
        link_qpos=arr["lq"], link_dof=arr["ld"], rotor_qpos=arr["rq"], rotor_dof=arr["rd"],
        tendon_id=arr["ten"], actuator_id=arr["act"], sensor_q1=arr["s1"], sensor_dq1=arr["s2"],
        sensor_q2=arr["s3"], sensor_dq2=arr["s4"], link_body=arr["body"],
    )
