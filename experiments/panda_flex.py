"""DSC on panda_flex: printed gains vs the tuning rule (see fjr_mujoco/arm_experiment.py).

The tuning rule needs dt = 1.08e-8 s on the Panda: the wrist's 6100 N m/rad spring on a ~4e-3 kg m^2 link-side
inertia gives lambda_max(M^-1 K) = 2.75e6 1/s^2 over the joint ranges, and the law's x3* = -G1 z2 (no
feed-forward) puts a closed-loop pole at -G1 lambda(M^-1 K) that the rotor stage must outrun. The tuned runs
therefore cover only TUNED_DURATION = 0.1 s of simulated time (9.3e6 steps, about 8-9 min of wall time each on
a 2-core laptop); they show whether the designed loop is bounded over that window and its error right after
the start, not a steady state (the slow link pole (c1 + 1) + 1/G1 ~ 3 1/s has a 0.35 s time constant). The
printed gains run at the model's dt = 2.5e-5 s and diverge within milliseconds.
The reference is centred on the key 'home' (q = 0 is outside the ranges of joint4 and joint6). No
tuned_projection run: theta-hat rises from 0.010 to 0.013 in 0.1 s, below the projection's upper bound 0.031,
so that run would be identical.
Measured (2-core laptop): both tuned runs bounded; max|z1| over [0.05, 0.1] s = 0.40 rad (sinusoid) and
0.35 rad (point-to-point), the law's static error at the home pose; peak |u| 4.3e6 and 1.9e6 N m within the
first ~10 us (the real Panda's limits are 87 / 12 N m; the model has none).

Usage: python experiments/panda_flex.py [--out DIR] [--duration S] [--tuned-duration S] [--video FILE]
"""

import sys

import numpy as np

from fjr_mujoco.arm_experiment import Setup, main

DURATION = 0.2        # simulated time of the printed runs [s] (they diverge within milliseconds)
TUNED_DURATION = 0.1  # simulated time of the tuned runs [s] (dt = 1.08e-8 s)
TRANSIENT = 0.05      # metrics from here [s]
AMPLITUDE = 0.2       # sinusoid amplitude [rad]
OMEGA = 2.0           # sinusoid angular frequency [rad/s]
MOVE = 0.05           # point-to-point displacement [rad] (peak rate 1.875 MOVE / MOVE_DURATION = 1.2 rad/s)
MOVE_T0 = 0.01        # [s]
MOVE_DURATION = 0.08  # [s]
HOME = (0.0, 0.0, 0.0, -np.pi / 2, 0.0, np.pi / 2, np.pi / 4)  # key 'home' [rad]

if __name__ == "__main__":
    sys.exit(main(Setup("panda_flex", DURATION, TRANSIENT, AMPLITUDE, OMEGA, MOVE, MOVE_T0, MOVE_DURATION,
                        offset=HOME, tuned_max_steps=1e7, tuned_duration=TUNED_DURATION, projection=False,
                        note=f"Tuned runs: {TUNED_DURATION:g} s only (the rule's dt = 1.08e-8 s); a bounded "
                             "window, not a steady state.")))
