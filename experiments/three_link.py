"""DSC on the three-link arm: printed gains vs the tuning rule (see fjr_mujoco/arm_experiment.py).

The bounds are designed on the workspace the references visit, q in [-1, 1]^3 rad (twice the sinusoid
amplitude; the point-to-point move stays in [0, 0.5]): on the whole box [-pi, pi]^3 the base-yaw inertia with
the arm pointing up (4.2e-3 kg m^2) makes the rule ask for dt = 3.4e-7 s; on the workspace box the fastest
spring mode is the elbow's (lambda_max(M^-1 K) = 1.46e4 1/s^2 at q = 0) and the rule gives dt = 1.68e-6 s
(about 1 min of wall time per simulated second on this machine).

Usage: python experiments/three_link.py [--out DIR] [--duration S] [--video FILE]
"""

import sys

from fjr_mujoco.arm_experiment import Setup, main

DURATION = 2.0        # simulated time [s]
TRANSIENT = 0.5       # metrics from here [s] (the slow link pole (1 + G1 (c1 + 1)) / G1 ~ 3 1/s)
AMPLITUDE = 0.5       # sinusoid amplitude [rad]
OMEGA = 1.0           # sinusoid angular frequency [rad/s]
MOVE = 0.5            # point-to-point displacement [rad]
MOVE_T0 = 0.2         # [s]
MOVE_DURATION = 1.5   # [s]
Q_RANGE = (-1.0, 1.0)  # design box angles [rad]: the workspace of both references with margin

if __name__ == "__main__":
    sys.exit(main(Setup("three_link", DURATION, TRANSIENT, AMPLITUDE, OMEGA, MOVE, MOVE_T0, MOVE_DURATION,
                        tuned_max_steps=3e6, design_q_range=Q_RANGE,
                        note="Design box restricted to the workspace q in [-1, 1]^3 rad (Q_RANGE); the tuned "
                             "runs use the rule's dt.")))
