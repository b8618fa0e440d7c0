"""``fjr flexify``: a rigid MJCF or URDF arm made into a flexible-joint model."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from fjr_mujoco.cli.common import EXIT_OK, name_list, per_joint_arg
from fjr_mujoco.errors import ConfigError, FjrError


def add_parser(sub) -> None:
    f = sub.add_parser("flexify", help="turn a rigid MJCF/URDF arm into a flexible-joint model", description=(
        "Write OUT, a flexible-joint MJCF following the fjr convention, and scene.xml beside it, from the rigid "
        "model IN (MJCF or URDF; package:// meshes are resolved, meshes MuJoCo cannot read converted). With "
        "--robot NAME, IN defaults to that robot's URDF and the drive values come from examples/robots.toml. The "
        "drive values are required: --stiffness and --rotor-inertia, a --drives FILE.toml, or --robot; each is "
        "one value for every flexible joint or a comma list, one per flexible joint in model order. Grippers, "
        "fingers and non-hinge joints are left rigid (welded) unless --joints names them. Every output is checked "
        "before any work; the input is never overwritten, and an existing file fjr flexify did not write is replaced "
        "only with --force."))
    f.add_argument("paths", nargs="+", metavar="[IN] OUT",
                   help="rigid MJCF or URDF file (optional with --robot) and the flexible-joint MJCF to write")
    f.add_argument("--robot", default=None, metavar="NAME",
                   help="sourced drive values (and the URDF) of NAME from examples/robots.toml: ur5, panda, z1")
    f.add_argument("--drives", default=None, metavar="FILE.toml",
                   help="drive values from a TOML file (keys stiffness, rotor_inertia, motor_damping, joints, "
                        "exclude, home, timestep; see examples/robots.toml)")
    f.add_argument("--stiffness", default=None, help="joint stiffness K [N m/rad], > 0")
    f.add_argument("--rotor-inertia", default=None, help="reflected rotor inertia J [kg m^2], > 0")
    f.add_argument("--motor-damping", default=None, help="motor viscous damping B [N m s/rad], >= 0 (default 0)")
    f.add_argument("--joints", action="append", default=None, metavar="NAMES",
                   help="joints to make flexible: comma list of names or glob patterns (default: every hinge but "
                        "grippers/fingers/hands)")
    f.add_argument("--exclude", action="append", default=None, metavar="NAMES",
                   help="joints to leave rigid: comma list of names or glob patterns")
    f.add_argument("--package-path", action="append", default=[], metavar="DIR",
                   help="folder holding robot packages, for package://NAME/... URIs (repeatable; also searched: "
                        "ROS_PACKAGE_PATH, AMENT_PREFIX_PATH, installed Python distributions' share folders)")
    f.add_argument("--timestep", type=float, default=None,
                   help="output time step [s] (default: 0.1 / the fastest spring mode, printed)")
    f.add_argument("--torque-limit", default=None, metavar="none|VALUE[,VALUE...]",
                   help="motors' rated torque [N m], one value or one per flexible joint (default: the URDF's "
                        "<limit effort>, or the MJCF's actuatorfrcrange / actuator forcerange; none: no limit)")
    f.add_argument("--control-rate", type=float, default=None, metavar="HZ",
                   help="the arm's published control rate [Hz] written into the model (default: --robot's "
                        "control_rate in examples/robots.toml, else none: fjr run then uses 1 kHz)")
    f.add_argument("--force", action="store_true",
                   help="replace an existing OUT, scene.xml or mesh folder that fjr flexify did not write (without "
                        "it such a file is refused; the input is never overwritten)")
    f.add_argument("--home", default=None, metavar="Q1,...",
                   help="link angles [rad] of the keyframe 'home', one per flexible joint (default: the input's "
                        "'home', else the joint-range midpoints)")


def cmd(a: argparse.Namespace) -> int:
    from fjr_mujoco.flexify import ROBOTS_TOML, build_flexible, load_drives
    from fjr_mujoco.packages import package_folders, resolve_uri
    from fjr_mujoco.robot import load_robot

    if len(a.paths) > 2:
        raise ConfigError(f"flexify: expected [IN] OUT, got {len(a.paths)} paths")
    cfg: dict = {}
    origin = "the command line"
    if a.robot is not None:
        cfg = load_drives(ROBOTS_TOML, a.robot)
        origin = f"{ROBOTS_TOML.name} [{a.robot}]"
    if a.drives is not None:
        cfg |= load_drives(a.drives)
        origin = f"{a.drives}" if a.robot is None else f"{origin} and {a.drives}"
    if len(a.paths) == 2:
        src, out = Path(a.paths[0]), Path(a.paths[1])
    else:
        if "urdf" not in cfg:
            raise ConfigError("flexify: give IN and OUT, or --robot NAME (which names its URDF) and OUT")
        try:
            src = resolve_uri(cfg["urdf"], ROBOTS_TOML.parent, package_folders(tuple(a.package_path)),
                              what=f"robot '{a.robot}' URDF")
        except FjrError as exc:
            raise ConfigError(f"{exc} (the URDFs of examples/robots.toml come from 'pip install "
                              "example-robot-data')") from None
        out = Path(a.paths[0])
    if not src.is_file():
        raise ConfigError(f"flexify: input file '{src}' does not exist")
    from fjr_mujoco.flexify import check_outputs, written_by_flexify
    check_outputs(src, out, scene=True, force=a.force)  # before any work: nothing lost, nothing raw
    replaced = [p for p in (out, out.parent / "scene.xml") if p.is_file()]
    ours = [written_by_flexify(p) for p in replaced]
    params = {}
    for opt, key in (("stiffness", "stiffness"), ("rotor-inertia", "rotor_inertia"),
                     ("motor-damping", "motor_damping")):
        text = getattr(a, opt.replace("-", "_"))
        params[key] = per_joint_arg(text, opt) if text is not None else cfg.get(key)
    missing = [k for k in ("stiffness", "rotor_inertia") if params[k] is None]
    if missing:
        raise ConfigError(
            f"flexify: no drive values for {' and '.join(missing)}: give --stiffness K and --rotor-inertia J "
            f"(one value or a comma list per joint), --drives FILE.toml, or --robot NAME (sourced values in "
            f"{ROBOTS_TOML}: ur5, panda, z1); fjr flexify has no default drive")
    if params["motor_damping"] is None:
        params["motor_damping"] = 0.0
    home = cfg.get("home")
    if a.home is not None:
        home = per_joint_arg(a.home, "home")
        home = [home] if isinstance(home, float) else home
    timestep = a.timestep if a.timestep is not None else cfg.get("timestep")
    torque_limit = cfg.get("torque_limit")
    if a.torque_limit is not None:
        torque_limit = "none" if a.torque_limit == "none" else per_joint_arg(a.torque_limit, "torque-limit")
    control_rate = a.control_rate if a.control_rate is not None else cfg.get("control_rate")
    argv = " ".join(x[2:] + "=" if x.startswith("--") else x for x in sys.argv[1:]).replace("= ", "=")
    header = (f"GENERATED by fjr flexify from {src.name} (command line, options without their '--'): {argv}\n"
              f"Drive values from {origin}.\n" + (cfg.get("sources", "") + "\n" if cfg.get("sources") else ""))
    try:
        rep = build_flexible(
            src, out, stiffness=params["stiffness"], rotor_inertia=params["rotor_inertia"],
            motor_damping=params["motor_damping"], joints=name_list(a.joints) or cfg.get("joints"),
            exclude=name_list(a.exclude) or cfg.get("exclude", ()), timestep=timestep, home=home,
            header=header.replace("--", "-"), package_path=a.package_path, scene=True, force=a.force,
            torque_limit=torque_limit, control_rate=control_rate)
    except ValueError as exc:
        raise ConfigError(" ".join(str(exc).split())) from None
    robot = load_robot(rep.scene)  # the output follows the convention (raises otherwise)
    print(f"fjr flexify: wrote {rep.path} and {rep.scene}"
          + (f" (replacing the previous {', '.join(p.name for p in replaced)}"
             + (", --force" if any(not was_ours for was_ours in ours) else "") + ")" if replaced else ""))
    print(f"  flexible joints ({len(rep.joints)}): {', '.join(rep.joints)}")
    if rep.rigid:
        print("  left rigid (welded at qpos0): " + "; ".join(f"{j} ({why})" for j, why in rep.rigid))
    print(f"  drive values from {origin}: K = {np.round(robot.stiffness, 6).tolist()} N m/rad, J = "
          f"{np.round(robot.rotor_inertia, 6).tolist()} kg m^2, B = {np.round(robot.motor_damping, 6).tolist()} "
          "N m s/rad")
    print(f"  keyframe 'home': q = {np.round(rep.home, 4).tolist()} rad ({rep.home_source})")
    print(f"  time step: {rep.timestep_rule}")
    lim = [v if np.isfinite(v) else None for v in rep.torque_limits]
    print(f"  motor torque limits (MuJoCo forcerange): {lim} N m"
          + (f"; control rate {rep.control_rate:g} Hz" if rep.control_rate is not None else ""))
    for note in rep.notes:
        print(f"  {note}")
    print(f"  run it: fjr run {rep.scene.parent} --duration 2   (the arms' default DSC law runs at dt = min(this "
          "step, 0.01 / omega_max); see 'fjr run --help')")
    return EXIT_OK


#: MuJoCo's warnings of a command with an output folder go to this file in it (appended, one line each)
