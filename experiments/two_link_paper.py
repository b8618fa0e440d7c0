"""DSC on two_link_paper (two copies of the paper's Sec. 5 link and drive): printed gains vs the tuning rule.

See fjr_mujoco/arm_experiment.py for what is run and written. Every run here uses the model's dt = 1 ms (the rule
asks for dt <= 4.9 ms on this arm), so the script takes seconds.

Usage: python experiments/two_link_paper.py [--out DIR] [--duration S] [--video FILE]
"""

import sys

from fjr_mujoco.arm_experiment import Setup, main

DURATION = 20.0       # simulated time [s] (the paper's 20 s)
TRANSIENT = 5.0       # metrics from here [s] (as the paper's single-link figures: t >= 5 s)
AMPLITUDE = 0.5       # sinusoid amplitude [rad] (the paper's qd = 0.5 sin(0.5 t) has the same amplitude)
OMEGA = 0.5           # sinusoid angular frequency [rad/s] (the paper's 0.5 rad/s)
MOVE = 0.5            # point-to-point displacement [rad]
MOVE_T0 = 0.5         # [s]
MOVE_DURATION = 4.0   # [s]

if __name__ == "__main__":
    sys.exit(main(Setup("two_link_paper", DURATION, TRANSIENT, AMPLITUDE, OMEGA, MOVE, MOVE_T0, MOVE_DURATION)))
