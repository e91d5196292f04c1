"""How long a return takes: in proportion to the square root of the part of its move's path it retraces.

A return undoes one phase move, from where the arm is back to where that move started. It used to take the full
`sequencer.move_duration.back` (0.5 s) however little of the move had run, and a stopped insert runs on average
about half its time (docs/returns.md). The rule here:

    T = back * sqrt(f),  f = |q_now - q_origin| / |q_destination - q_origin|  (joint space, clipped to [0, 1]),
    T >= RETURN_FLOOR,

keeps every return's peak acceleration at that of a full return and lowers its peak speed: a minimum-jerk move
over a distance D in time T peaks at a = 5.77 D / T^2 and v = 1.875 D / T, so with D = f D_full and
T = back sqrt(f), a_peak is the full return's and v_peak is sqrt(f) times its. A full return (f = 1: the
calibration's returns and every return that undoes a completed move) keeps `back`. The distance is measured in
joint space, where the controller tracks the move, for the straight edge paths too (their joint paths are
within a few per cent of their chords; the fraction only scales a timing).
"""

import numpy as np

# The shortest return: five time constants of the arm's position loop (kp = 2500 s^-2 on the shoulder and elbow,
# critically damped with kd = 100 s^-1: 20 ms), so the arm tracks even the shortest return rather than lagging
# a move that is over before it responds; it also spans five of the sequencer's 20 ms ticks.
RETURN_FLOOR = 0.1  # s


def retraced_fraction(q_now, origin, destination) -> float:
    """The part of a move's joint-space path (origin -> destination) that a return from q_now to `origin`
    retraces, in [0, 1]. A move of zero length counts as retraced whole."""
    full = float(np.linalg.norm(np.asarray(destination, dtype=float) - np.asarray(origin, dtype=float)))
    if full <= 0.0:
        return 1.0
    return float(min(1.0, np.linalg.norm(np.asarray(q_now, dtype=float) - np.asarray(origin, dtype=float)) / full))


def return_duration(back: float, fraction: float, floor: float = RETURN_FLOOR) -> float:
    """T = back * sqrt(fraction), at least `floor` (and never more than back): see the module docstring."""
    if not (np.isfinite(back) and back > 0):
        raise ValueError(f"return_duration: back must be a finite number of seconds > 0, got {back!r}")
    if not (np.isfinite(fraction) and 0.0 <= fraction <= 1.0):
        raise ValueError(f"return_duration: fraction must be in [0, 1], got {fraction!r}")
    return float(min(back, max(floor, back * np.sqrt(fraction))))
