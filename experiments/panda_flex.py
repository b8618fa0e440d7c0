"""DSC on panda_flex: printed gains vs the tuning rule (see experiments/_multilink.py).

The tuning rule needs dt ~ 1.1e-8 s on the Panda (stiff 25 kN m/rad springs, a 2.8e-3 kg m^2 lightest link-side
inertia): the tuned run is skipped and the summary says so. The printed gains run at the model's dt = 2.5e-5 s.
The reference is centred on the key 'home' (q = 0 is outside the ranges of joint4 and joint6).

Usage: python experiments/panda_flex.py [--out DIR] [--duration S] [--video FILE]
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _multilink import Setup, main  # noqa: E402

DURATION = 0.2        # simulated time [s] (the printed run diverges within milliseconds)
TRANSIENT = 0.1       # metrics from here [s]
AMPLITUDE = 0.2       # sinusoid amplitude [rad]
OMEGA = 2.0           # sinusoid angular frequency [rad/s]
MOVE = 0.2            # point-to-point displacement [rad]
MOVE_T0 = 0.02        # [s]
MOVE_DURATION = 0.15  # [s]
HOME = (0.0, 0.0, 0.0, -np.pi / 2, 0.0, np.pi / 2, np.pi / 4)  # key 'home' [rad]

if __name__ == "__main__":
    sys.exit(main(Setup("panda_flex", DURATION, TRANSIENT, AMPLITUDE, OMEGA, MOVE, MOVE_T0, MOVE_DURATION,
                        offset=HOME, note="Tuned run not feasible: the rule needs dt ~ 1.1e-8 s on this model.")))
