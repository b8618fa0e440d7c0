"""The keyframe ``home`` and a ``scene.xml`` with a floor, a light and a camera ``front`` framing the arm."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from pathlib import Path

import mujoco
import numpy as np

from fjr_mujoco.errors import ModelError

#: Text that marks a file as written by fjr flexify (the scene's camera comment; the model's header).
FLEXIFY_MARK = "written by fjr flexify"


SCENE_FOVY = 45.0  # deg, vertical field of view of the 'front' camera


SCENE_DIRECTION = np.array([1.0, -1.0, 0.6])  # from the arm towards the camera: front-right, above


def home_keyframe(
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


def reach(model: mujoco.MjModel, qpos: np.ndarray) -> tuple[np.ndarray, float]:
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
    (see :func:`reach`) for the motion about it, as the shipped models' scenes do."""
    centre, radius = reach(model, qpos)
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
