"""DSC on the two-link planar arm: printed gains vs the tuning rule (see fjr_mujoco/arm_experiment.py).

Usage: python experiments/two_link_planar.py [--out DIR] [--duration S] [--video FILE]
"""

import sys

from fjr_mujoco.arm_experiment import Setup, main

DURATION = 20.0       # simulated time [s] (the paper's 20 s; tuned runs: dt = 4.06e-5 s, ~1.4 s wall per simulated s)
TRANSIENT = 1.0       # metrics from here [s]
AMPLITUDE = 0.5       # sinusoid amplitude [rad]
OMEGA = 1.0           # sinusoid angular frequency [rad/s]
MOVE = 0.5            # point-to-point displacement [rad]
MOVE_T0 = 0.5         # [s]
MOVE_DURATION = 2.0   # [s]

if __name__ == "__main__":
    sys.exit(main(Setup("two_link_planar", DURATION, TRANSIENT, AMPLITUDE, OMEGA, MOVE, MOVE_T0, MOVE_DURATION)))
