"""Regenerate panda_flex.xml from panda_rigid.xml with fjr_mujoco.flexify.

Run from the repository root:  python models/panda_flex/make_panda_flex.py
Every number below is documented, with its source, in README.md beside this file.
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))  # the repository root, so that fjr_mujoco imports without installing

from fjr_mujoco.flexify import flexify  # noqa: E402

JOINTS = [f"joint{i}" for i in range(1, 8)]

# Joint stiffness K [N m/rad]: Harmonic Drive CHA-A series engineering data (doc. 1018854, 08/2018 V03,
# Sec. 6.20, Table 54.4), ratio > 50, middle torque region K2: CHA-20A 25e3 for axes 1-4, CHA-14A 6.1e3 for
# axes 5-7. The gear sizes are an ASSUMPTION matched to the Panda's torque limits (87 N m / 12 N m); Franka
# does not publish its gears or joint stiffness.
STIFFNESS = {j: 25.0e3 for j in JOINTS[:4]} | {j: 6.1e3 for j in JOINTS[4:]}

# Reflected rotor inertia J [kg m^2]: Franka's values for the FR3 as listed in
# RobotLocomotion/drake, manipulation/models/franka_description/README.md (assumed to hold for the Panda).
ROTOR_INERTIA = {
    "joint1": 0.605721456,
    "joint2": 0.605721456,
    "joint3": 0.462474144,
    "joint4": 0.462474144,
    "joint5": 0.205544064,
    "joint6": 0.205544064,
    "joint7": 0.205544064,
}

# Motor viscous damping B [N m s/rad]: not modelled (no published linear value), 0.
MOTOR_DAMPING = 0.0

# Rated joint torque [N m] (MuJoCo enforces it on the motors, forcerange): Franka's published limits, 87 N m for
# joints 1-4 and 12 N m for joints 5-7 (Franka Control Interface documentation, "Robot and interface
# specifications", tau_max; the same as the Panda URDF's <limit effort>).
TORQUE_LIMIT = {j: 87.0 for j in JOINTS[:4]} | {j: 12.0 for j in JOINTS[4:]}

# Control rate [Hz]: the Franka Control Interface's real-time loop runs at 1 kHz (libfranka documentation).
CONTROL_RATE = 1000.0

# Time step [s]: the fastest spring mode of the linearised model at the "home" key is about 6.5e3 rad/s (wrist
# links against the wrist springs; README.md), so dt = 2.5e-5 s gives dt * omega_max = 0.16.
TIMESTEP = 2.5e-5

HEADER = """\
Franka Emika Panda with flexible joints (Spong's reduced model), GENERATED: do not edit by hand.
Produced by  python models/panda_flex/make_panda_flex.py  which runs
  fjr_mujoco.flexify.flexify("panda_rigid.xml", "panda_flex.xml", stiffness=K, rotor_inertia=J, motor_damping=0)
Link inertials: Gaz, Cognetti, Oliva, Robuffo Giordano, De Luca, IEEE RA-L 2019 (see panda_rigid.xml).
K [N m/rad]: joints 1-4 25e3, joints 5-7 6.1e3 (Harmonic Drive CHA-20A / CHA-14A K2, assumed gear sizes).
J [kg m^2] (armature of the rotor joints): 0.6057, 0.6057, 0.4625, 0.4625, 0.2055, 0.2055, 0.2055 (Franka FR3
values listed in the Drake franka_description README). dt = 2.5e-5 s (fastest spring mode ~6.5e3 rad/s).
Rated torque (motor forcerange) [N m]: 87 (joints 1-4), 12 (joints 5-7), Franka's published tau_max.
Control rate 1 kHz (custom numeric control_rate): the Franka Control Interface's real-time loop.
MuJoCo writes 6 significant digits.
See README.md beside this file."""


def main() -> None:
    flexify(
        HERE / "panda_rigid.xml",
        HERE / "panda_flex.xml",
        stiffness=STIFFNESS,
        rotor_inertia=ROTOR_INERTIA,
        motor_damping=MOTOR_DAMPING,
        joints=JOINTS,
        timestep=TIMESTEP,
        header=HEADER,
        torque_limit=TORQUE_LIMIT,
        control_rate=CONTROL_RATE,
    )


if __name__ == "__main__":
    main()
