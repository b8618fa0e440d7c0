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

from fjr_mujoco.flexify.build import (
    DT_OMEGA,
    MESH_FOLDER_MARK,
    FlexifyReport,
    build_flexible,
    check_outputs,
    flexify,
    written_by_flexify,
)
from fjr_mujoco.flexify.drives import DRIVE_KEYS, ROBOTS_TOML, load_drives
from fjr_mujoco.flexify.joints import DEFAULT_RIGID_PATTERNS
from fjr_mujoco.flexify.scene import FLEXIFY_MARK, scene_xml

__all__ = ["DEFAULT_RIGID_PATTERNS", "DRIVE_KEYS", "DT_OMEGA", "FLEXIFY_MARK", "MESH_FOLDER_MARK", "ROBOTS_TOML",
           "FlexifyReport", "build_flexible", "check_outputs", "flexify", "load_drives", "scene_xml",
           "written_by_flexify"]
