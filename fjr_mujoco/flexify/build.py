"""Building the flexible model: the outputs checked before any work, the rigid input loaded, joints chosen, rotors
added, the time step, the files written."""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from fjr_mujoco.errors import ModelError
from fjr_mujoco.flexify.drives import ParamLike, per_joint, torque_limits
from fjr_mujoco.flexify.joints import all_joint_names, check_free_names, select_joints, weld
from fjr_mujoco.flexify.rotors import add_rotor, extend_keys, joint_qpos_slice, joint_qvel_slice
from fjr_mujoco.flexify.scene import FLEXIFY_MARK, home_keyframe, scene_xml

#: Automatic time step: dt = DT_OMEGA / omega_max, rounded down to 2 significant digits (``fjr run`` refuses
#: dt * fastest_mode > 0.2, see fjr_mujoco.simulate.check_timestep; 0.1 against the larger linearised mode).
DT_OMEGA = 0.1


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


def flexify(in_path: str | os.PathLike[str], out_path: str | os.PathLike[str], **options) -> Path:
    """Write a flexible-joint MJCF model built from a rigid MJCF or URDF arm; returns ``out_path`` as a Path.

    The keyword arguments are those of :func:`build_flexible` (``stiffness`` and ``rotor_inertia`` required), which
    also returns what it decided."""
    return build_flexible(in_path, out_path, **options).path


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
        return build_model(in_path, out_path, stiffness=stiffness, rotor_inertia=rotor_inertia,
                           motor_damping=motor_damping, joints=joints, exclude=exclude, weld_rigid=weld_rigid,
                           timestep=timestep, home=home, header=header, package_path=package_path, contacts=contacts,
                           scene=scene, torque_limit=torque_limit, control_rate=control_rate)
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
    if root_tag(in_path) == "robot":  # a URDF's meshes are copied into the mesh folder
        check_dir_target(mesh_dir, what="flexify: mesh folder")
        files.append(("mesh folder", mesh_dir))
    for what, p in files:
        if (p.exists() or p.is_symlink()) and not force and not written_by_flexify(p):
            raise OutputError(f"flexify: the {what} {p} exists and was not written by fjr flexify; give --force "
                              f"(force=True) to replace it, or choose another OUT")
    return mesh_dir


def root_tag(path: Path) -> str | None:
    """The root element's tag of the XML file ``path`` (None if it cannot be read)."""
    try:
        return ET.parse(path).getroot().tag
    except (OSError, ET.ParseError):
        return None


def build_model(in_path: Path, out_path: Path, *, stiffness, rotor_inertia, motor_damping, joints, exclude, weld_rigid,
           timestep, home, header, package_path, contacts, scene, torque_limit, control_rate) -> FlexifyReport:
    """build_flexible's work, once its outputs are checked."""
    from fjr_mujoco.atomic import write_text
    from fjr_mujoco.robot import check_angle_units, spring_mode_max

    notes: list[str] = []
    spec, is_urdf, prepared = load_spec(in_path, out_path, tuple(package_path))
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
        raise ModelError(f"flexify: MuJoCo could not compile '{in_path}': {one_line(exc)}") from exc

    names, left_rigid = select_joints(rigid, in_path, joints, tuple(exclude))
    rigid_names = [j for j, _ in left_rigid]
    k = per_joint(stiffness, "stiffness", names, "N m/rad", strictly_positive=True, rigid=rigid_names)
    inertia = per_joint(rotor_inertia, "rotor_inertia", names, "kg m^2", strictly_positive=True, rigid=rigid_names)
    damping = per_joint(motor_damping, "motor_damping", names, "N m s/rad", strictly_positive=False,
                         rigid=rigid_names)
    limits = torque_limits(rigid, names, torque_limit, rigid_names, notes)
    if control_rate is not None and (isinstance(control_rate, bool) or not isinstance(control_rate, (int, float))
                                     or not (math.isfinite(control_rate) and control_rate > 0)):
        raise ModelError(f"flexify: control_rate must be a finite number > 0 [Hz], got {control_rate!r}")
    check_free_names(spec, names, in_path)
    if timestep is not None:
        if isinstance(timestep, bool) or not isinstance(timestep, (int, float)) or not (
            math.isfinite(timestep) and timestep > 0
        ):
            raise ModelError(f"flexify: timestep must be a finite number > 0 [s], got {timestep!r}")
        spec.option.timestep = float(timestep)

    rigid_qpos = {n: joint_qpos_slice(rigid, n) for n in all_joint_names(rigid)}
    rigid_qvel = {n: joint_qvel_slice(rigid, n) for n in all_joint_names(rigid)}
    old_keys = [(np.array(key.qpos, dtype=float), np.array(key.qvel, dtype=float)) for key in spec.keys]

    if weld_rigid:
        for jname, _ in left_rigid:
            weld(spec, jname, in_path)
    for name in names:
        add_rotor(spec, rigid, name, k[name], inertia[name], damping[name], limits[name])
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
        rebase_asset_dirs(spec, in_path, out_path)
    try:
        flex = spec.compile()
    except Exception as exc:
        raise ModelError(f"flexify: the flexible-joint model built from '{in_path}' does not compile: "
                         f"{one_line(exc)}") from exc

    extend_keys(spec, flex, names, rigid_qpos, rigid_qvel, old_keys, rigid)
    home_q, home_source = home_keyframe(spec, flex, names, home, in_path, notes)
    try:
        flex = spec.compile()
    except Exception as exc:
        raise ModelError(f"flexify: could not add the keyframe 'home' to the model built from '{in_path}': "
                         f"{one_line(exc)}") from exc
    key = mujoco.mj_name2id(flex, mujoco.mjtObj.mjOBJ_KEY, "home")
    omega_lin = spring_mode_max(flex, flex.key_qpos[key])
    omega_rule = fastest_mode_estimate(flex, names)
    omega = max(omega_lin, omega_rule)
    if timestep is None:
        dt = round_down(DT_OMEGA / omega)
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
                         f"unless --allow-large-dt (a timestep of at most {round_down(0.2 / omega_rule):.2g} s "
                         f"passes)")
    try:
        spec.compile()
        xml = spec.to_xml()
        if prepared is not None:  # mesh files were absolute paths into the asset folder beside the output
            xml = xml.replace(f'"{prepared.asset_dir}{os.sep}', f'"{prepared.asset_dir.name}/')
    except Exception as exc:
        raise ModelError(f"flexify: could not write the model built from '{in_path}': {one_line(exc)}") from exc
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


def one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def round_down(x: float) -> float:
    """x rounded down to 2 significant digits (a time step that stays below the bound)."""
    e = math.floor(math.log10(x)) - 1
    return float(f"{math.floor(x / 10.0**e + 1e-9)}e{e}")


def fastest_mode_estimate(model: mujoco.MjModel, names: list[str]) -> float:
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


def load_spec(path: Path, out_path: Path, package_path: tuple) -> tuple[mujoco.MjSpec, bool, object]:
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
        raise ModelError(f"flexify: MuJoCo could not load '{path}': {one_line(exc)}") from exc


def rebase_asset_dirs(spec: mujoco.MjSpec, in_path: Path, out_path: Path) -> None:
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
