"""DSC on the three-link arm: printed gains vs the tuning rule (see experiments/_multilink.py).

The tuning rule needs dt ~ 1.1e-6 s here (about 100 s of wall time per simulated second), so the default
duration is 0.4 s: it shows the transient and the first part of the tracking, not a steady state.

Usage: python experiments/three_link.py [--out DIR] [--duration S] [--video FILE]
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _multilink import Setup, main  # noqa: E402

DURATION = 0.4        # simulated time [s] (short: the rule's dt is 1.1e-6 s)
TRANSIENT = 0.2       # metrics from here [s]
AMPLITUDE = 0.5       # sinusoid amplitude [rad]
OMEGA = 4.0           # sinusoid angular frequency [rad/s] (fast enough to move within 0.4 s)
MOVE = 0.2            # point-to-point displacement [rad]
MOVE_T0 = 0.05        # [s]
MOVE_DURATION = 0.3   # [s]

if __name__ == "__main__":
    sys.exit(main(Setup("three_link", DURATION, TRANSIENT, AMPLITUDE, OMEGA, MOVE, MOVE_T0, MOVE_DURATION,
                        note="Short duration (0.4 s) because the tuned run needs dt = 1.1e-6 s.")))
