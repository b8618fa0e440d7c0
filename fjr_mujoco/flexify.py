"""Turn a rigid arm (MJCF or URDF) into a flexible-joint MJCF model (Spong's reduced model).

For every chosen hinge joint ``<j>`` the output gets, following the project's flexible-joint convention:

- a rotor body ``<j>_rotor_body``, a child of the link body's parent, with the link body's pose, carrying a
  co-axial hinge ``<j>_rotor`` (``armature`` = reflected rotor inertia, ``damping`` = motor viscous damping) and a
  negligible mass (1e-6 kg) and inertia (1e-9 kg m^2);
- a fixed tendon ``<j>_spring`` = q_j - q_rotor with ``stiffness`` = K and ``springlength`` 0, i.e. the joint
  spring tau = K (q_j - q_rotor) on both joints;
- a motor ``<j>_motor`` on ``<j>_rotor`` (gear 1), its torque rating as MuJoCo's ``forcerange`` (forcelimited):
  the ``torque_limit`` given, else the rigid joint's ``actuatorfrcrange`` (where MuJoCo's URDF import puts
  ``<limit effort=...>``), else the ``forcerange`` of the actuator that drove ``<j>``; none (unlimited, with a note)
  when the input gives none; actuators that drove ``<j>`` are removed;
- sensors ``<j>_pos``, ``<j>_vel``, ``<j>_rotor_pos``, ``<j>_rotor_vel``.

Joints that are not made flexible are welded (removed, the body fixed at its ``qpos0`` pose, with the actuators,
sensors and equality constraints that used them): by default every non-hinge joint and every hinge whose name
matches a gripper/finger/hand pattern (:data:`DEFAULT_RIGID_PATTERNS`); ``joints`` / ``exclude`` choose by names
or glob patterns. The output gets a keyframe ``home`` (the input's, the given ``home``, or the joint-range
midpoints) and, unless given, a time step chosen from the fastest spring mode (:data:`DT_OMEGA` / omega_max).
URDFs from robot packages are prepared by :mod:`fjr_mujoco.packages` (``package://`` URIs, meshes MuJoCo cannot
read); their geoms get contacts disabled (the testbed's plant is eq. 1-3, without contacts).

The link joint's ``armature`` is set to 0: in a rigid model it stands for the rotor inertia, which now lives on the
rotor joint (the link-side mass matrix of the reduced model holds no rotor inertia). Keyframes are extended with
rotor positions/velocities equal to the link ones (zero spring deflection) and their controls reset to zero. The
model is renamed after the output file's stem.

Note: MuJoCo's XML writer (``MjSpec.to_xml``) keeps 6 significant digits, so numbers in the written file agree with
the source to about 1e-6 relative.
"""

from __future__ import annotations

import fnmatch
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from fjr_mujoco.errors import ModelError
from fjr_mujoco.resources import shipped

__all__ = ["DEFAULT_RIGID_PATTERNS", "DT_OMEGA", "FLEXIFY_MARK", "MESH_FOLDER_MARK", "FlexifyReport", "build_flexible",
           "check_outputs", "flexify", "scene_xml", "written_by_flexify"]

#: Hinges whose (lower-cased) name matches one of these stay rigid unless ``joints`` names them.
DEFAULT_RIGID_PATTERNS = ("*finger*", "*gripper*", "*hand*")
#: Automatic time step: dt = DT_OMEGA / omega_max, rounded down to 2 significant digits (``fjr run`` refuses
#: dt * fastest_mode > 0.2, see fjr_mujoco.simulate.check_timestep; 0.1 against the larger linearised mode).
DT_OMEGA = 0.1

ParamLike = float | Mapping[str, float]

ROTOR_MASS = 1e-6  # kg, negligible rotor body mass (the rotor's inertia is the rotor joint's armature)
ROTOR_INERTIA = 1e-9  # kg m^2, negligible rotor body inertia
ROTOR_VISUAL_RADIUS = 0.03  # m, visual-only disc marking the rotor
ROTOR_VISUAL_HALF_LENGTH = 0.01  # m

_JOINT_TYPE_NAMES = {
    mujoco.mjtJoint.mjJNT_FREE: "free",
    mujoco.mjtJoint.mjJNT_BALL: "ball",
    mujoco.mjtJoint.mjJNT_SLIDE: "slide",
    mujoco.mjtJoint.mjJNT_HINGE: "hinge",
}



@dataclass
class FlexifyReport:
    """What :func:`build_flexible` wrote and decided. ``joints``: the flexible joints, in model order; ``rigid``:
    (joint, why) for every joint left rigid (welded, or kept as it was with ``weld_rigid=False``); ``timestep`` [s]
    with ``timestep_rule`` (how it was chosen); ``omega_max`` [rad/s]: the fastest linearised spring mode at
    ``home`` (n,) [rad]; ``notes``: lines the caller should print (mesh conversions, warnings); ``torque_limits``
    [N m] the motors' ratings (inf: none); ``control_rate`` [Hz] written to the model (None: none)."""

    path: Path
    joints: tuple[str, ...]
    rigid: tuple[tuple[str, str], ...]
    timestep: float
    timestep_rule: str
    omega_max: float
    home: np.ndarray
    home_source: str
    scene: Path | None = None
    notes: list[str] = field(default_factory=list)
    torque_limits: tuple[float, ...] = ()  # [N m] per flexible joint, inf: none
    control_rate: float | None = None  # [Hz] written to the model, or None


def flexify(
    in_path: str | os.PathLike[str],
    out_path: str | os.PathLike[str],
    *,
    stiffness: ParamLike,
    rotor_inertia: ParamLike,
    motor_damping: ParamLike = 0.0,
    joints: Iterable[str] | None = None,
    timestep: float | None = None,
    header: str | None = None,
    **options,
) -> Path:
    """Write a flexible-joint MJCF model built from a rigid MJCF or URDF arm; returns ``out_path`` as a Path.

    The arguments are those of :func:`build_flexible` (which also returns what it decided)."""
    return build_flexible(in_path, out_path, stiffness=stiffness, rotor_inertia=rotor_inertia,
                          motor_damping=motor_damping, joints=joints, timestep=timestep, header=header,
                          **options).path


def build_flexible(
    in_path: str | os.PathLike[str],
    out_path: str | os.PathLike[str],
    *,
    stiffness: ParamLike,
    rotor_inertia: ParamLike,
    motor_damping: ParamLike = 0.0,
    joints: Iterable[str] | None = None,
    exclude: Iterable[str] = (),
    weld_rigid: bool = True,
    timestep: float | None = None,
    home: Mapping[str, float] | Iterable[float] | None = None,
    header: str | None = None,
    package_path: Iterable[str | os.PathLike[str]] = (),
    contacts: bool | None = None,
    scene: bool = False,
    torque_limit: ParamLike | str | None = None,
    control_rate: float | None = None,
    force: bool = False,
) -> FlexifyReport:
    """Write a flexible-joint MJCF model built from a rigid MJCF or URDF arm.

    Args:
        in_path: rigid model file, MJCF (``<mujoco>``) or URDF (``<robot>``). URDF mesh URIs ``package://NAME/...``
            are resolved through ``package_path`` and the usual robot-package folders (:mod:`fjr_mujoco.packages`).
        out_path: where the flexible-joint MJCF is written (the parent folder is created); URDF meshes are copied
            or converted into ``<out stem>_meshes/`` beside it.
        stiffness: joint spring stiffness K [N m/rad], > 0; one float for all joints, a dict joint name -> K, or a
            list with one value per flexible joint in model order.
        rotor_inertia: reflected rotor inertia J (gear ratio squared times motor inertia) [kg m^2], > 0; float,
            dict or list.
        motor_damping: motor viscous damping B [N m s/rad], >= 0; float, dict or list.
        joints: names or glob patterns of the hinge joints to make flexible; ``None``: every hinge whose name does
            not match :data:`DEFAULT_RIGID_PATTERNS` (grippers, fingers, hands).
        exclude: names or glob patterns of joints to leave rigid.
        weld_rigid: weld the joints that are not made flexible (needed for ``fjr run``, which accepts only link and
            rotor hinges); False keeps them as they are.
        timestep: the output's ``<option timestep>`` [s], > 0; ``None``: DT_OMEGA / omega_max, omega_max the
            fastest spring mode linearised at ``home`` (or fjr_mujoco.robot.RobotModel.fastest_mode, the estimate
            ``fjr run`` checks, when larger).
        home: link angles [rad] of the keyframe ``home`` written to the output, a dict joint -> angle or one value
            per flexible joint; ``None``: the input's keyframe ``home`` if it has one, else the range midpoints.
        header: text written as an XML comment at the top of the output (provenance, sources); default
            "GENERATED by fjr flexify ...". A later call replaces the output without ``force`` only if it names
            flexify (:func:`written_by_flexify`).
        package_path: extra folders holding robot packages (for ``package://`` URIs).
        contacts: keep the geoms' contacts; ``None``: kept for MJCF input, disabled for URDF input.
        scene: also write ``scene.xml`` beside the output (floor, light, a ``front`` camera framing the arm).
        torque_limit: the motors' rated torque [N m], > 0 (float, dict or list), written as MuJoCo's motor
            ``forcerange``; ``"none"``: no limit; ``None``: the input's (URDF ``<limit effort>``, which MuJoCo imports
            as the joint's ``actuatorfrcrange``, or the forcerange of the MJCF actuator on the joint), none with a note
            for the joints where it gives none.
        control_rate: the arm's published control rate [Hz], written as ``<custom><numeric name="control_rate">``
            (``fjr run``'s default control rate); ``None``: none written.
        force: replace an existing output (model, ``scene.xml``, mesh folder) that fjr flexify did not write
            (:func:`written_by_flexify`); without it such a file is refused before any work. The input is never
            overwritten, ``force`` or not.

    Every output is checked before any work (:func:`check_outputs`); the files are written atomically, and a mesh
    folder this call created is removed again when it fails.

    Returns:
        a :class:`FlexifyReport`.

    Raises:
        ModelError (a ValueError): the input file is missing or is not MJCF/URDF, a mesh or package cannot be
            found, MuJoCo cannot compile it, a joint name or pattern matches nothing, a chosen joint is not a
            hinge, a body holds more than one joint, an output name is already taken, or a parameter is missing,
            unknown or out of range. The message names the file, joint or parameter.
        OutputError (a ValueError): an output is the input, cannot be written, or is a file flexify did not write
            (without ``force``).
    """
    in_path = Path(in_path)
    out_path = Path(out_path)
    if scene and out_path.name == "scene.xml":
        raise ModelError(f"flexify: the output '{out_path}' must not be named scene.xml (the scene is written "
                         "beside it under that name)")
    mesh_dir = check_outputs(in_path, out_path, scene=scene, force=force)
    made = [p for p in (mesh_dir, *mesh_dir.parents) if not (p.exists() or p.is_symlink())]  # folders a failure
    try:  # removes again (the mesh folder and the missing parents of OUT that this call would create)
        return _build(in_path, out_path, stiffness=stiffness, rotor_inertia=rotor_inertia, motor_damping=motor_damping,
                      joints=joints, exclude=exclude, weld_rigid=weld_rigid, timestep=timestep, home=home,
                      header=header, package_path=package_path, contacts=contacts, scene=scene,
                      torque_limit=torque_limit, control_rate=control_rate)
    except BaseException:
        if made and mesh_dir.is_dir():  # a failed call leaves no copied meshes behind
            import shutil
            shutil.rmtree(mesh_dir, ignore_errors=True)
        for p in made[1:]:  # then the parents it created, if they stayed empty
            try:
                p.rmdir()
            except OSError:
                break
        raise


#: Text that marks a file as written by fjr flexify (the scene's camera comment; the model's header).
FLEXIFY_MARK = "written by fjr flexify"
#: File that marks a mesh folder as written by fjr flexify.
MESH_FOLDER_MARK = ".written-by-fjr-flexify"


def written_by_flexify(path: str | os.PathLike[str]) -> bool:
    """Whether the existing file or folder ``path`` was written by fjr flexify (so it may be replaced without
    ``force``): a mesh folder holding :data:`MESH_FOLDER_MARK` (or empty), an XML file whose text holds
    :data:`FLEXIFY_MARK` or whose leading comment names flexify (the header every output carries)."""
    path = Path(path)
    if path.is_dir():
        return (path / MESH_FOLDER_MARK).is_file() or not any(path.iterdir())
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            head = f.read(1 << 16)
    except OSError:
        return False
    if FLEXIFY_MARK in head:
        return True
    text = head.lstrip()
    return text.startswith("<!--") and "flexify" in text[:text.find("-->")]


def check_outputs(in_path: str | os.PathLike[str], out_path: str | os.PathLike[str], *, scene: bool = False,
                  force: bool = False) -> Path:
    """Refuse, before any work, outputs of :func:`build_flexible` that would lose data or fail at the end: an
    output (the model, ``scene.xml`` beside it, the URDF mesh folder ``<stem>_meshes/``) that is the input, that
    cannot be written (a folder where the file goes, a parent that is a file, no write permission), or that exists
    and was not written by fjr flexify (unless ``force``). Returns the mesh folder's path (used for URDF input).
    Raises OutputError naming the path and the reason."""
    from fjr_mujoco.atomic import check_dir_target, check_file_target
    from fjr_mujoco.errors import OutputError

    in_path, out_path = Path(in_path), Path(out_path)
    mesh_dir = out_path.resolve().parent / f"{out_path.stem}_meshes"
    files = [("OUT", out_path)] + ([("scene", out_path.parent / "scene.xml")] if scene else [])
    for what, p in files:
        if in_path.is_file() and (p.resolve() == in_path.resolve() or (p.exists() and os.path.samefile(p, in_path))):
            raise OutputError(f"flexify: the {what} file {p} is the input {in_path}; fjr flexify never overwrites "
                              f"its input: choose another OUT" + (" (the scene is written beside OUT as scene.xml)"
                                                                  if what == "scene" else ""))
        check_file_target(p, what=f"flexify: {what}")
    if _root_tag(in_path) == "robot":  # a URDF's meshes are copied into the mesh folder
        check_dir_target(mesh_dir, what="flexify: mesh folder")
        files.append(("mesh folder", mesh_dir))
    for what, p in files:
        if (p.exists() or p.is_symlink()) and not force and not written_by_flexify(p):
            raise OutputError(f"flexify: the {what} {p} exists and was not written by fjr flexify; give --force "
                              f"(force=True) to replace it, or choose another OUT")
    return mesh_dir


def _root_tag(path: Path) -> str | None:
    """The root element's tag of the XML file ``path`` (None if it cannot be read)."""
    try:
        return ET.parse(path).getroot().tag
    except (OSError, ET.ParseError):
        return None


def _build(in_path: Path, out_path: Path, *, stiffness, rotor_inertia, motor_damping, joints, exclude, weld_rigid,
           timestep, home, header, package_path, contacts, scene, torque_limit, control_rate) -> FlexifyReport:
    """build_flexible's work, once its outputs are checked."""
    from fjr_mujoco.atomic import write_text
    from fjr_mujoco.robot import check_angle_units, spring_mode_max

    notes: list[str] = []
    spec, is_urdf, prepared = _load_spec(in_path, out_path, tuple(package_path))
    if prepared is not None and prepared.asset_dir.is_dir():
        write_text(prepared.asset_dir / MESH_FOLDER_MARK, f"meshes of {out_path.name}, {FLEXIFY_MARK} from "
                                                          f"{in_path.name}; replaced when it is run again\n")
    if prepared is not None:
        notes += prepared.notes
    if not is_urdf:
        notes += check_angle_units(spec, str(in_path))
    try:
        rigid = spec.compile()
    except Exception as exc:  # mujoco raises ValueError; keep the file name in the message
        raise ModelError(f"flexify: MuJoCo could not compile '{in_path}': {_one_line(exc)}") from exc

    names, left_rigid = _select_joints(rigid, in_path, joints, tuple(exclude))
    rigid_names = [j for j, _ in left_rigid]
    k = _per_joint(stiffness, "stiffness", names, "N m/rad", strictly_positive=True, rigid=rigid_names)
    inertia = _per_joint(rotor_inertia, "rotor_inertia", names, "kg m^2", strictly_positive=True, rigid=rigid_names)
    damping = _per_joint(motor_damping, "motor_damping", names, "N m s/rad", strictly_positive=False,
                         rigid=rigid_names)
    limits = _torque_limits(rigid, names, torque_limit, rigid_names, notes)
    if control_rate is not None and (isinstance(control_rate, bool) or not isinstance(control_rate, (int, float))
                                     or not (math.isfinite(control_rate) and control_rate > 0)):
        raise ModelError(f"flexify: control_rate must be a finite number > 0 [Hz], got {control_rate!r}")
    _check_free_names(spec, names, in_path)
    if timestep is not None:
        if isinstance(timestep, bool) or not isinstance(timestep, (int, float)) or not (
            math.isfinite(timestep) and timestep > 0
        ):
            raise ModelError(f"flexify: timestep must be a finite number > 0 [s], got {timestep!r}")
        spec.option.timestep = float(timestep)

    rigid_qpos = {n: _joint_qpos_slice(rigid, n) for n in _all_joint_names(rigid)}
    rigid_qvel = {n: _joint_qvel_slice(rigid, n) for n in _all_joint_names(rigid)}
    old_keys = [(np.array(key.qpos, dtype=float), np.array(key.qvel, dtype=float)) for key in spec.keys]

    if weld_rigid:
        for jname, _ in left_rigid:
            _weld(spec, jname, in_path)
    for name in names:
        _add_rotor(spec, rigid, name, k[name], inertia[name], damping[name], limits[name])
    if control_rate is not None:
        spec.add_numeric(name="control_rate", data=[float(control_rate)])
    if contacts is None:
        contacts = not is_urdf
    if not contacts:
        for g in spec.geoms:
            g.contype = 0
            g.conaffinity = 0

    spec.modelname = out_path.stem
    if not is_urdf:
        _rebase_asset_dirs(spec, in_path, out_path)
    try:
        flex = spec.compile()
    except Exception as exc:
        raise ModelError(f"flexify: the flexible-joint model built from '{in_path}' does not compile: "
                         f"{_one_line(exc)}") from exc

    _extend_keys(spec, flex, names, rigid_qpos, rigid_qvel, old_keys, rigid)
    home_q, home_source = _home(spec, flex, names, home, in_path, notes)
    try:
        flex = spec.compile()
    except Exception as exc:
        raise ModelError(f"flexify: could not add the keyframe 'home' to the model built from '{in_path}': "
                         f"{_one_line(exc)}") from exc
    key = mujoco.mj_name2id(flex, mujoco.mjtObj.mjOBJ_KEY, "home")
    omega_lin = spring_mode_max(flex, flex.key_qpos[key])
    omega_rule = _fastest_mode_estimate(flex, names)
    omega = max(omega_lin, omega_rule)
    if timestep is None:
        dt = _round_down(DT_OMEGA / omega)
        spec.option.timestep = dt
        rule = (f"dt = {DT_OMEGA:g} / omega_max rounded down = {dt:.3g} s, omega_max = {omega:.4g} rad/s (largest of "
                f"the springs linearised at 'home', {omega_lin:.4g} rad/s, and fjr run's per-joint estimate "
                f"RobotModel.fastest_mode, {omega_rule:.4g} rad/s); fjr run checks dt * fastest_mode = "
                f"{dt * omega_rule:.3g} <= 0.2")
    else:
        dt = float(timestep)
        rule = (f"dt = {dt:.3g} s as given: dt * omega_max = {dt * omega:.3g} (omega_max = {omega:.4g} rad/s, "
                f"springs linearised at 'home'); dt * fastest_mode = {dt * omega_rule:.3g}, which fjr run needs "
                f"to be at most 0.2")
        if dt * omega_rule > 0.2:
            notes.append(f"WARNING: timestep {dt:g} s is too large for the springs: {rule}; fjr run will refuse it "
                         f"unless --allow-large-dt (a timestep of at most {_round_down(0.2 / omega_rule):.2g} s "
                         f"passes)")
    try:
        spec.compile()
        xml = spec.to_xml()
        if prepared is not None:  # mesh files were absolute paths into the asset folder beside the output
            xml = xml.replace(f'"{prepared.asset_dir}{os.sep}', f'"{prepared.asset_dir.name}/')
    except Exception as exc:
        raise ModelError(f"flexify: could not write the model built from '{in_path}': {_one_line(exc)}") from exc
    if header is None:  # the mark that lets a later call replace this file without force
        header = f"GENERATED by fjr flexify (fjr_mujoco.flexify) from {in_path.name}."
    if "--" in header:
        raise ModelError("flexify: header must not contain '--' (it is written inside an XML comment)")
    xml = f"<!--\n{header.rstrip()}\n-->\n" + xml
    write_text(out_path, xml)
    scene_path = None
    if scene:
        scene_path = out_path.parent / "scene.xml"
        write_text(scene_path, scene_xml(flex, out_path.name, flex.key_qpos[key]))
    rigid_out = tuple((j, why if weld_rigid else f"{why}; kept as it was (weld_rigid=False)")
                      for j, why in left_rigid)
    return FlexifyReport(path=out_path, joints=tuple(names), rigid=rigid_out, timestep=dt, timestep_rule=rule,
                         omega_max=omega, home=home_q, home_source=home_source, scene=scene_path, notes=notes,
                         torque_limits=tuple(limits[n] for n in names), control_rate=control_rate)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _round_down(x: float) -> float:
    """x rounded down to 2 significant digits (a time step that stays below the bound)."""
    e = math.floor(math.log10(x)) - 1
    return float(f"{math.floor(x / 10.0**e + 1e-9)}e{e}")


def _fastest_mode_estimate(model: mujoco.MjModel, names: list[str]) -> float:
    """RobotModel.fastest_mode's per-joint estimate (at qpos0) without requiring the full convention."""
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, d, full)
    best = 0.0
    for n in names:
        ld = model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]
        rd = model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{n}_rotor")]
        kk = model.tendon_stiffness[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, f"{n}_spring")]
        best = max(best, math.sqrt(kk * (1.0 / full[rd, rd] + 1.0 / full[ld, ld])))
    return best

# ----------------------------------------------------------------------------------------------------- loading


def _load_spec(path: Path, out_path: Path, package_path: tuple) -> tuple[mujoco.MjSpec, bool, object]:
    """The input as an MjSpec, whether it is a URDF, and the PreparedURDF (None for MJCF)."""
    from fjr_mujoco.packages import prepare_urdf

    if not path.is_file():
        raise ModelError(f"flexify: input file '{path}' does not exist (expected an MJCF or URDF file)")
    try:
        root = ET.parse(path).getroot().tag
    except ET.ParseError as exc:
        raise ModelError(
            f"flexify: '{path}' is not an XML file ({exc}); expected MJCF (<mujoco>) or URDF (<robot>)"
        ) from exc
    if root not in ("mujoco", "robot"):
        raise ModelError(
            f"flexify: '{path}' has root element <{root}>; expected MJCF (<mujoco>) or URDF (<robot>)"
        )
    prepared = None
    try:
        if root == "robot":
            prepared = prepare_urdf(path, out_path.resolve().parent / f"{out_path.stem}_meshes",
                                    package_path=package_path)
            spec = mujoco.MjSpec.from_string(prepared.xml)
            # prepare_urdf already dropped the <visual> elements; MuJoCo's discardvisual would also drop every geom
            # once flexify turns contacts off (it discards geoms with contype = conaffinity = 0)
            spec.compiler.discardvisual = False
            return spec, True, prepared
        return mujoco.MjSpec.from_file(str(path)), False, None
    except ModelError:
        raise
    except Exception as exc:
        raise ModelError(f"flexify: MuJoCo could not load '{path}': {_one_line(exc)}") from exc


def _all_joint_names(model: mujoco.MjModel) -> list[str]:
    return [model.joint(i).name for i in range(model.njnt)]


def _is_pattern(text: str) -> bool:
    return any(c in text for c in "*?[")


def _select_joints(
    model: mujoco.MjModel, path: Path, joints: Iterable[str] | None, exclude: tuple[str, ...]
) -> tuple[list[str], list[tuple[str, str]]]:
    """(flexible joints in model order, [(joint left rigid, why)])."""
    all_names = _all_joint_names(model)
    types = {model.joint(i).name: mujoco.mjtJoint(int(model.jnt_type[i])) for i in range(model.njnt)}
    hinges = [n for n in all_names if types[n] == mujoco.mjtJoint.mjJNT_HINGE]
    if any(not n for n in all_names):
        raise ModelError(f"flexify: '{path}' has an unnamed joint; name every joint")
    if isinstance(joints, str):
        raise ModelError(f"flexify: joints must be a list of joint names or patterns, got the string '{joints}'")
    if isinstance(exclude, str):
        raise ModelError(f"flexify: exclude must be a list of joint names or patterns, got the string '{exclude}'")
    why: dict[str, str] = {}
    for n in all_names:
        if types[n] != mujoco.mjtJoint.mjJNT_HINGE:
            why[n] = f"a {_JOINT_TYPE_NAMES[types[n]]} joint (only hinges can be flexible)"
    if joints is None:
        chosen = []
        for n in hinges:
            pat = next((p for p in DEFAULT_RIGID_PATTERNS if fnmatch.fnmatchcase(n.lower(), p)), None)
            if pat is None:
                chosen.append(n)
            else:
                why[n] = f"name matches '{pat}' (a gripper/finger/hand joint; name it in --joints to make it flexible)"
    else:
        items = list(joints)
        if not items:
            raise ModelError("flexify: joints is empty; pass None for every hinge joint or a list of names")
        seen: set[str] = set()
        picked: set[str] = set()
        for n in items:
            if not isinstance(n, str):
                raise ModelError(f"flexify: joints must be names or patterns (strings), got {n!r}")
            if n in seen:
                raise ModelError(f"flexify: joint '{n}' is listed twice in joints")
            seen.add(n)
            if _is_pattern(n):
                hits = [h for h in all_names if fnmatch.fnmatchcase(h, n)]
                if not hits:
                    raise ModelError(f"flexify: joints pattern '{n}' matches no joint of '{path}'; joints are: "
                                     f"{', '.join(all_names)}")
                picked.update(h for h in hits if types[h] == mujoco.mjtJoint.mjJNT_HINGE)
                continue
            if n not in types:
                raise ModelError(
                    f"flexify: '{path}' has no joint named {n!r}; hinge joints are: {', '.join(hinges) or 'none'}"
                )
            if types[n] != mujoco.mjtJoint.mjJNT_HINGE:
                raise ModelError(
                    f"flexify: joint '{n}' in '{path}' is a {_JOINT_TYPE_NAMES[types[n]]} joint; "
                    "only hinge joints can be made flexible"
                )
            picked.add(n)
        chosen = [h for h in hinges if h in picked]
        for h in hinges:
            if h not in picked:
                why[h] = "not chosen by --joints"
    for p in exclude:
        if not isinstance(p, str):
            raise ModelError(f"flexify: exclude must be names or patterns (strings), got {p!r}")
        hits = [h for h in all_names if fnmatch.fnmatchcase(h, p)]
        if not hits:
            raise ModelError(f"flexify: exclude '{p}' matches no joint of '{path}'; joints are: {', '.join(all_names)}")
        for h in hits:
            if h in chosen:
                chosen.remove(h)
                why[h] = f"excluded by '{p}'"
    if not chosen:
        raise ModelError(f"flexify: no hinge joint of '{path}' is left to make flexible (hinges: "
                         f"{', '.join(hinges) or 'none'}; left rigid: {', '.join(why) or 'none'})")
    for n in chosen:
        body = model.jnt_bodyid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]
        if model.body_jntnum[body] != 1:
            raise ModelError(
                f"flexify: joint '{n}' shares body '{model.body(body).name}' with "
                f"{model.body_jntnum[body] - 1} other joint(s); a flexible hinge must be its body's only joint"
            )
    return chosen, [(n, why[n]) for n in all_names if n in why]


def _per_joint(
    value: ParamLike, label: str, names: list[str], unit: str, *, strictly_positive: bool, rigid: list[str] = ()
) -> dict[str, float]:
    """Per-joint values for ``names``; dict entries for joints left rigid (``rigid``) are ignored."""
    bound = "> 0" if strictly_positive else ">= 0"
    if isinstance(value, (list, tuple, np.ndarray)):
        vals = list(value)
        if len(vals) != len(names):
            raise ModelError(f"flexify: {label}: {len(vals)} values for {len(names)} flexible joints "
                             f"({', '.join(names)})")
        value = dict(zip(names, vals, strict=True))
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - set(names) - set(rigid))
        if unknown:
            raise ModelError(
                f"flexify: {label} names joint(s) {unknown} that are not being made flexible; "
                f"expected keys among {names}"
            )
        missing = [n for n in names if n not in value]
        if missing:
            raise ModelError(f"flexify: {label} has no value for joint(s) {missing}")
        raw = {n: value[n] for n in names}
    else:
        raw = {n: value for n in names}
    out: dict[str, float] = {}
    for n, v in raw.items():
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
            raise ModelError(f"flexify: {label} for joint '{n}' must be a number [{unit}], got {v!r}")
        v = float(v)
        if not math.isfinite(v) or (v <= 0.0 if strictly_positive else v < 0.0):
            raise ModelError(f"flexify: {label} for joint '{n}' must be finite and {bound} [{unit}], got {v!r}")
        out[n] = v
    return out


def _check_free_names(spec: mujoco.MjSpec, names: list[str], path: Path) -> None:
    taken = {
        "body": {b.name for b in spec.bodies},
        "joint": {j.name for j in spec.joints},
        "tendon": {t.name for t in spec.tendons},
        "actuator": {a.name for a in spec.actuators},
        "sensor": {s.name for s in spec.sensors},
    }
    for n in names:
        wanted = {
            "body": [f"{n}_rotor_body"],
            "joint": [f"{n}_rotor"],
            "tendon": [f"{n}_spring"],
            "actuator": [f"{n}_motor"],
            "sensor": [f"{n}_pos", f"{n}_vel", f"{n}_rotor_pos", f"{n}_rotor_vel"],
        }
        for kind, new in wanted.items():
            for w in new:
                if w in taken[kind]:
                    raise ModelError(
                        f"flexify: '{path}' already has a {kind} named '{w}', which flexify must create for "
                        f"joint '{n}'; is the model already flexible?"
                    )


# ---------------------------------------------------------------------------------------------------- building


def _torque_limits(rigid: mujoco.MjModel, names: list[str], given, rigid_names: list[str],
                   notes: list[str]) -> dict[str, float]:
    """Rated motor torque [N m] per flexible joint (inf: none); see build_flexible's ``torque_limit``."""
    if isinstance(given, str):
        if given != "none":
            raise ModelError(f"flexify: torque_limit must be numbers [N m] or 'none', got '{given}'")
        return dict.fromkeys(names, math.inf)
    if given is not None:
        return _per_joint(given, "torque_limit", names, "N m", strictly_positive=True, rigid=rigid_names)
    out: dict[str, float] = {}
    for n in names:
        jid = mujoco.mj_name2id(rigid, mujoco.mjtObj.mjOBJ_JOINT, n)
        lim = math.inf
        if rigid.jnt_actfrclimited[jid]:
            lo, hi = rigid.jnt_actfrcrange[jid]
            lim = float(min(-lo, hi))
        for a in range(rigid.nu):
            if (rigid.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and rigid.actuator_trnid[a, 0] == jid
                    and rigid.actuator_forcelimited[a]):
                lo, hi = rigid.actuator_forcerange[a]
                lim = min(lim, float(abs(rigid.actuator_gear[a, 0]) * min(-lo, hi)))
        out[n] = lim if lim > 0 else math.inf
    missing = [n for n in names if math.isinf(out[n])]
    if missing:
        notes.append(f"note: the input gives no torque limit (URDF <limit effort=...>, MJCF actuatorfrcrange or "
                     f"actuator forcerange) for {', '.join(missing)}: their motors are unlimited (--torque-limit "
                     "sets a rating)")
    return out


def _add_rotor(
    spec: mujoco.MjSpec, rigid: mujoco.MjModel, name: str, k: float, inertia: float, damping: float,
    torque_limit: float = math.inf,
) -> None:
    jid = mujoco.mj_name2id(rigid, mujoco.mjtObj.mjOBJ_JOINT, name)
    body = rigid.jnt_bodyid[jid]
    parent = rigid.body_parentid[body]
    parent_spec = spec.worldbody if parent == 0 else spec.body(rigid.body(parent).name)
    if parent_spec is None:
        raise ModelError(f"flexify: cannot find the parent body of joint '{name}' in the spec")

    link_joint = spec.joint(name)
    link_joint.armature = 0.0  # the rotor inertia moves to the rotor joint
    if rigid.jnt_actfrclimited[jid]:  # the rating moves to the motor (no actuator acts on the link joint)
        link_joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE

    # Same frame as the link body at qpos0 (compiled pose relative to the compiled parent), so the rotor hinge with
    # the link hinge's local pos/axis is co-axial with it.
    rotor_body = parent_spec.add_body(
        name=f"{name}_rotor_body", pos=rigid.body_pos[body].copy(), quat=rigid.body_quat[body].copy()
    )
    rotor_body.explicitinertial = True
    rotor_body.mass = ROTOR_MASS
    rotor_body.ipos = [0.0, 0.0, 0.0]
    rotor_body.iquat = [1.0, 0.0, 0.0, 0.0]
    rotor_body.inertia = [ROTOR_INERTIA] * 3

    pos = rigid.jnt_pos[jid].copy()
    axis = rigid.jnt_axis[jid].copy()
    rotor = rotor_body.add_joint(
        name=f"{name}_rotor", type=mujoco.mjtJoint.mjJNT_HINGE, pos=pos, axis=axis
    )
    rotor.armature = inertia
    rotor.damping = [damping, 0.0, 0.0] if np.ndim(rotor.damping) else damping
    rotor.frictionloss = 0.0
    rotor.limited = mujoco.mjtLimited.mjLIMITED_FALSE
    rotor.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
    rotor.ref = float(rigid.qpos0[rigid.jnt_qposadr[jid]])  # zero spring deflection at qpos0

    geom = rotor_body.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER)
    geom.fromto = np.concatenate([pos - ROTOR_VISUAL_HALF_LENGTH * axis, pos + ROTOR_VISUAL_HALF_LENGTH * axis])
    geom.size = [ROTOR_VISUAL_RADIUS, 0.0, 0.0]
    geom.contype = 0
    geom.conaffinity = 0
    geom.group = 2
    geom.rgba = [0.8, 0.4, 0.1, 1.0]

    tendon = spec.add_tendon(name=f"{name}_spring")
    tendon.stiffness = [k, 0.0, 0.0] if np.ndim(tendon.stiffness) else k
    tendon.springlength = [0.0, 0.0]
    tendon.damping = [0.0, 0.0, 0.0] if np.ndim(tendon.damping) else 0.0
    tendon.wrap_joint(name, 1.0)
    tendon.wrap_joint(f"{name}_rotor", -1.0)

    for act in list(spec.actuators):
        if act.trntype in (mujoco.mjtTrn.mjTRN_JOINT, mujoco.mjtTrn.mjTRN_JOINTINPARENT) and act.target == name:
            spec.delete(act)
    motor = spec.add_actuator(name=f"{name}_motor", target=f"{name}_rotor", trntype=mujoco.mjtTrn.mjTRN_JOINT)
    motor.set_to_motor()
    motor.gear = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    if math.isfinite(torque_limit):  # the rating, enforced by MuJoCo on the applied torque (actuator_force)
        motor.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        motor.forcerange = [-torque_limit, torque_limit]
    else:
        motor.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE

    for suffix, jname, stype in (
        ("pos", name, mujoco.mjtSensor.mjSENS_JOINTPOS),
        ("vel", name, mujoco.mjtSensor.mjSENS_JOINTVEL),
        ("rotor_pos", f"{name}_rotor", mujoco.mjtSensor.mjSENS_JOINTPOS),
        ("rotor_vel", f"{name}_rotor", mujoco.mjtSensor.mjSENS_JOINTVEL),
    ):
        spec.add_sensor(name=f"{name}_{suffix}", type=stype, objtype=mujoco.mjtObj.mjOBJ_JOINT, objname=jname)


def _joint_qpos_slice(model: mujoco.MjModel, name: str) -> slice:
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
    start = model.jnt_qposadr[jid]
    end = model.jnt_qposadr[jid + 1] if jid + 1 < model.njnt else model.nq
    return slice(start, end)


def _joint_qvel_slice(model: mujoco.MjModel, name: str) -> slice:
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
    start = model.jnt_dofadr[jid]
    end = model.jnt_dofadr[jid + 1] if jid + 1 < model.njnt else model.nv
    return slice(start, end)


def _extend_keys(
    spec: mujoco.MjSpec,
    flex: mujoco.MjModel,
    names: list[str],
    rigid_qpos: dict[str, slice],
    rigid_qvel: dict[str, slice],
    old_keys: list[tuple[np.ndarray, np.ndarray]],
    rigid: mujoco.MjModel,
) -> None:
    """Re-lay keyframes for the new joint order: rotors start at their link's position and velocity."""
    source = {f"{n}_rotor": n for n in names}
    for key, (qpos_old, qvel_old) in zip(spec.keys, old_keys, strict=True):
        qpos_old = qpos_old if qpos_old.size == rigid.nq else rigid.qpos0.copy()
        qvel_old = qvel_old if qvel_old.size == rigid.nv else np.zeros(rigid.nv)
        qpos = flex.qpos0.copy()
        qvel = np.zeros(flex.nv)
        for i in range(flex.njnt):
            jname = flex.joint(i).name
            src = source.get(jname, jname)
            if src in rigid_qpos:
                qpos[_joint_qpos_slice(flex, jname)] = qpos_old[rigid_qpos[src]]
                qvel[_joint_qvel_slice(flex, jname)] = qvel_old[rigid_qvel[src]]
        key.qpos = qpos
        key.qvel = qvel
        key.ctrl = np.zeros(flex.nu)


def _rebase_asset_dirs(spec: mujoco.MjSpec, in_path: Path, out_path: Path) -> None:
    """Keep mesh/texture file references valid when the output lives in another folder."""
    in_dir = in_path.resolve().parent
    out_dir = out_path.resolve().parent
    if in_dir == out_dir:
        return
    for attr in ("meshdir", "texturedir"):
        current = getattr(spec, attr, "") or ""
        if os.path.isabs(current):
            continue
        if attr == "meshdir" and not (len(spec.meshes) or len(spec.hfields)):
            continue
        if attr == "texturedir" and not len(spec.textures):
            continue
        setattr(spec, attr, os.path.relpath(in_dir / current, out_dir) + os.sep)


# ------------------------------------------------------------------------------------------ rigid joints, home


def _weld(spec: mujoco.MjSpec, name: str, path: Path) -> None:
    """Remove joint ``name`` (its body stays at its qpos0 pose) and what refers to it: actuators, sensors,
    joint equality constraints. A tendon through it is refused (the tendon's length would change meaning)."""
    for t in spec.tendons:
        for w in t.path if hasattr(t, "path") else []:
            if getattr(w, "target", None) == name:
                raise ModelError(f"flexify: joint '{name}' of '{path}' is to be left rigid but tendon '{t.name}' "
                                 "wraps it; make it flexible or remove the tendon")
    for act in list(spec.actuators):
        if act.target == name:
            spec.delete(act)
    for sen in list(spec.sensors):
        if sen.objtype == mujoco.mjtObj.mjOBJ_JOINT and sen.objname == name:
            spec.delete(sen)
    for eq in list(spec.equalities):
        if eq.type == mujoco.mjtEq.mjEQ_JOINT and name in (eq.name1, eq.name2):
            spec.delete(eq)
    spec.delete(spec.joint(name))


def _home(
    spec: mujoco.MjSpec,
    flex: mujoco.MjModel,
    names: list[str],
    home: Mapping[str, float] | Iterable[float] | None,
    path: Path,
    notes: list[str],
) -> tuple[np.ndarray, str]:
    """Write the keyframe 'home' (links and rotors at the same angles, zero velocity and control) and return its
    link angles (n,) [rad] and where they came from. Warns when an angle lies outside its joint's range."""
    jids = [mujoco.mj_name2id(flex, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
    ranges = [(float(flex.jnt_range[j, 0]), float(flex.jnt_range[j, 1])) if flex.jnt_limited[j] else None
              for j in jids]
    existing = next((k for k in spec.keys if k.name == "home"), None)
    if home is not None:
        if isinstance(home, Mapping):
            unknown = sorted(set(home) - set(names))
            missing = [n for n in names if n not in home]
            if unknown or missing:
                raise ModelError(f"flexify: home must give an angle for each flexible joint {names}; "
                                 f"unknown {unknown}, missing {missing}")
            q = np.array([float(home[n]) for n in names])
        else:
            q = np.asarray(list(home), dtype=float)
            if q.shape != (len(names),):
                raise ModelError(f"flexify: home has {q.size} value(s) for {len(names)} flexible joints "
                                 f"({', '.join(names)})")
        if not np.all(np.isfinite(q)):
            raise ModelError(f"flexify: home angles must be finite [rad], got {q.tolist()}")
        for n, v, r in zip(names, q, ranges, strict=True):
            if r is not None and not (r[0] <= v <= r[1]):
                raise ModelError(f"flexify: home angle {v:g} rad of joint '{n}' is outside its range "
                                 f"[{r[0]:.4g}, {r[1]:.4g}] rad")
        source = "given (--home)"
    elif existing is not None:
        qpos = np.asarray(existing.qpos, dtype=float)
        q = np.array([qpos[flex.jnt_qposadr[j]] for j in jids])
        for n, v, r in zip(names, q, ranges, strict=True):
            if r is not None and not (r[0] <= v <= r[1]):
                notes.append(f"WARNING: the input's keyframe 'home' puts joint '{n}' at {v:.4g} rad, outside its "
                             f"range [{r[0]:.4g}, {r[1]:.4g}] rad")
        return q, "the input's keyframe 'home'"
    else:
        q = np.array([0.5 * (r[0] + r[1]) if r is not None else 0.0 for r in ranges])
        source = "the joint-range midpoints (0 for unlimited joints)"
    qpos = flex.qpos0.copy()
    for j, n, v in zip(jids, names, q, strict=True):
        qpos[flex.jnt_qposadr[j]] = v
        qpos[flex.jnt_qposadr[mujoco.mj_name2id(flex, mujoco.mjtObj.mjOBJ_JOINT, f"{n}_rotor")]] = v
    if existing is None:
        existing = spec.add_key(name="home")
    existing.qpos = qpos
    existing.qvel = np.zeros(flex.nv)
    existing.ctrl = np.zeros(flex.nu)
    if flex.na:
        existing.act = np.zeros(flex.na)
    return q, source


# ------------------------------------------------------------------------------------------------------- scene

SCENE_FOVY = 45.0  # deg, vertical field of view of the 'front' camera
SCENE_DIRECTION = np.array([1.0, -1.0, 0.6])  # from the arm towards the camera: front-right, above


def _reach(model: mujoco.MjModel, qpos: np.ndarray) -> tuple[np.ndarray, float]:
    """(centre (3,), radius [m]) of a sphere holding every pose: centred on the first joint's anchor, radius the
    sum of the distances along the chain (anchors, then the farthest body or geom carried by the last joint)."""
    d = mujoco.MjData(model)
    d.qpos[:] = qpos
    mujoco.mj_forward(model, d)
    links = [i for i in range(model.njnt) if not model.joint(i).name.endswith("_rotor")]
    anchors = [d.xanchor[i].copy() for i in links] or [d.xpos[0].copy()]
    radius = float(sum(np.linalg.norm(b - a) for a, b in zip(anchors[:-1], anchors[1:], strict=True)))
    last = anchors[-1]
    last_body = int(model.jnt_bodyid[links[-1]]) if links else 0

    def below(b: int) -> bool:  # b is last_body or one of its descendants
        while b > 0 and b != last_body:
            b = int(model.body_parentid[b])
        return b == last_body

    tail = [d.xpos[b] for b in range(1, model.nbody) if below(b)]
    tail += [d.geom_xpos[g] for g in range(model.ngeom) if below(int(model.geom_bodyid[g]))]
    radius += max((float(np.linalg.norm(p - last)) for p in tail), default=0.0)
    return anchors[0], max(radius, 0.1)


def scene_xml(model: mujoco.MjModel, robot_file: str, qpos: np.ndarray) -> str:
    """A ``scene.xml`` including ``robot_file``: floor, light, skybox and a camera ``front`` (from the front-right,
    above) that frames the arm's bodies and geoms at pose ``qpos`` (nq,) with a margin of a quarter of its reach
    (see :func:`_reach`) for the motion about it, as the shipped models' scenes do."""
    centre, radius = _reach(model, qpos)
    d = mujoco.MjData(model)
    d.qpos[:] = qpos
    mujoco.mj_forward(model, d)
    pts = np.vstack([d.xpos[1:], d.geom_xpos]) if model.ngeom else d.xpos[1:]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    look = 0.5 * (lo + hi)
    # the arm at qpos plus a quarter of its reach for the motion about it
    frame = 0.5 * float(np.linalg.norm(hi - lo)) + 0.25 * radius
    direction = SCENE_DIRECTION / np.linalg.norm(SCENE_DIRECTION)
    dist = frame / math.tan(math.radians(SCENE_FOVY / 2))
    pos = look + dist * direction
    fwd = -direction
    x = np.cross(fwd, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(x, fwd)
    fmt = " ".join
    return f"""<mujoco model="{Path(robot_file).stem} scene">
  <include file="{robot_file}"/>
  <statistic center="{fmt(f'{v:.4g}' for v in look)}" extent="{2 * radius:.4g}"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global offwidth="1280" offheight="960"/>
  </visual>
  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="512"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
      markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>
  <worldbody>
    <light pos="0 -2 3" dir="0 0.6 -1" directional="true"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane" contype="0" conaffinity="0"/>
    <!-- {FLEXIFY_MARK}: frames the arm at 'home' within {frame:.3g} m of {fmt(f'{v:.3g}' for v in look)} -->
    <camera name="front" pos="{fmt(f'{v:.4g}' for v in pos)}"
      xyaxes="{fmt(f'{v:.4f}' for v in (*x, *y))}" fovy="{SCENE_FOVY:g}"/>
  </worldbody>
</mujoco>
"""


# ------------------------------------------------------------------------------------------------- drive files

#: Sourced drive values per robot (``fjr flexify --robot NAME``), in the repository's examples folder.
ROBOTS_TOML = shipped("examples") / "robots.toml"
DRIVE_KEYS = ("stiffness", "rotor_inertia", "motor_damping", "joints", "exclude", "home", "timestep", "control_rate",
              "torque_limit", "urdf",
              "sources")


def load_drives(path: str | os.PathLike[str], robot: str | None = None) -> dict:
    """Drive values from a TOML file: its top level, or the table ``robot`` (``examples/robots.toml`` style).

    Keys: ``stiffness``, ``rotor_inertia``, ``motor_damping`` (a number, or a table joint -> value), ``joints``,
    ``exclude`` (lists of names or patterns), ``home`` (table joint -> rad), ``timestep`` [s], ``control_rate``
    [Hz] (the arm's published rate), ``torque_limit`` (a number or table joint -> N m), ``urdf`` (a path
    or ``package://`` URI of the rigid arm), ``sources`` (text written into the output's header). Unknown keys are
    refused with ConfigError naming the file and the valid keys."""
    try:
        import tomllib
    except ModuleNotFoundError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    from fjr_mujoco.errors import ConfigError

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"drive file '{path}' does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"drive file '{path}' is not valid TOML: {exc}") from None
    if robot is not None:
        robots = sorted(k for k, v in data.items() if isinstance(v, dict))
        if robot not in data or not isinstance(data[robot], dict):
            raise ConfigError(f"robot '{robot}' is not in '{path}'; robots there: {', '.join(robots) or '(none)'}")
        data = data[robot]
    unknown = sorted(set(data) - set(DRIVE_KEYS))
    if unknown:
        raise ConfigError(f"drive file '{path}'{f' [{robot}]' if robot else ''}: unknown key(s) {unknown}; valid "
                          f"keys: {', '.join(DRIVE_KEYS)}")
    return dict(data)
