"""The ranges a scenario's numbers must lie in for a run to be valid.

A finite number can still break a run: an organ at 1e300 m overflows the marking's
geometry, a 1e-300 m box gives NaN sampling weights, 1e300 cycles cannot be allocated.
These bounds are far beyond any surgical scene (an abdomen is ~0.3 m across, organs are
millimetres to decimetres, a task lasts minutes) and well inside what the numerics
handle, so a scenario outside them is refused when it is loaded, naming the key, instead
of failing (or running with NaN) later. ``scenarios/README.md`` lists them per key.
"""

from __future__ import annotations

import math

from vfix._numbers import is_real
from vfix.errors import ScenarioError
from vfix.geometry.shapes import MAX_SURFACE_SAMPLES

#: Largest coordinate of a position (organ centre, pivot, trocar, goal, point) [m].
MAX_POSITION_M = 100.0
#: Range of an organ's size (radius, half extent, semi-axis; a mesh's bounding box) [m].
MIN_SIZE_M, MAX_SIZE_M = 1e-5, 10.0
#: Largest displacement of a moving organ (amplitude, trajectory coordinate, tracking
#: noise) and of a fixture's offsets (margin, mark scatter, marking noise) [m].
MAX_OFFSET_M = 1.0
#: Largest hull inflation factor (the paper uses 1.1-1.2).
MAX_INFLATION = 10.0
#: Largest count of marks or surface samples (the surface sampler's own bound).
MAX_POINTS = MAX_SURFACE_SAMPLES
#: CoACD's concavity threshold range (``DecompositionSettings`` checks the same).
COACD_THRESHOLD = (0.01, 1.0)
#: Most pieces of a CoACD decomposition (fixture or judge); the shipped files use 32-64.
MAX_PIECES = 1000
#: Range of the control period [s]; most task cycles (``duration_s / dt_s``): the log
#: takes ~300 bytes per cycle, 3 GB at this bound.
MIN_DT_S, MAX_DT_S = 1e-5, 0.01
MAX_CYCLES = 10_000_000
#: Latest time of a goal [s]: the longest task there can be (MAX_CYCLES of MAX_DT_S,
#: ~28 h). A goal after the scenario's own ``duration_s`` is kept: a shortened run (a
#: bench, a quick comparison) is the first part of the full task.
MAX_GOAL_TIME_S = MAX_CYCLES * MAX_DT_S
#: Longest time between two marks of a key position [s]; slowest marking tip speed [m/s]
#: (at 1 mm/s a 0.1 m transit already takes 100 s of simulated time).
MAX_MARKING_TRANSIT_S = 60.0
MIN_MARKING_SPEED_M_S = 1e-3
#: Largest breathing phase magnitude [rad] (one period of sin^2n is pi; larger phases
#: only lose the time's precision).
MAX_PHASE_RAD = 2 * math.pi
#: Largest delay of a tracked organ pose (``latency_s``) [s]: tracking systems lag by
#: tens of milliseconds; a pose a second old no longer describes a breathing organ.
MAX_LATENCY_S = 1.0
#: Most of its own smallest width an organ may move in one control cycle. The judge
#: looks at cycle instants only: an organ moving more than its width per cycle can pass
#: through the shaft unseen between two of them. At a quarter, anything it passes
#: through (the shaft, the tip) is inside it at >= 3 consecutive instants, with room
#: left for the instrument's own motion in the same cycle.
MAX_CYCLE_MOTION_FRACTION = 0.25
#: Largest peak speed of any point of a moving organ [m/s]. Tissue moves far slower
#: (a breathing liver ~0.02 m/s, the fastest shipped organ 0.10 m/s, a beating heart's
#: wall ~0.1-0.2 m/s); this keeps the largest documented breath (1 m at 0.5 Hz,
#: ~2 m/s) valid and refuses what no instrument could follow.
MAX_ORGAN_SPEED_M_S = 3.0
#: Largest tremor amplitude on the operator's tip reference [m] (physiological tremor is
#: 0.05-0.5 mm, a pathological one a few mm).
MAX_TREMOR_M = 0.01
#: Largest standard deviation of the force noise on the operator's hand [N] (a hand on a
#: master handle pushes with a few newtons).
MAX_HAND_NOISE_N = 100.0
#: Largest position-mode tracking gain [1/s]: a time constant of 1 ms, one default
#: control cycle; a faster gain only overshoots (the shipped hands use 10-30).
MAX_TRACKING_GAIN_PER_S = 1000.0
#: Largest tip speed clamp of the operator [m/s]: 40x the default (0.15) and far
#: beyond any surgeon's hand (a quick gesture is ~0.5 m/s).
MAX_OPERATOR_SPEED_M_S = 10.0
#: Largest tremor frequency [Hz]: physiological tremor is 8-12 Hz; faster shaking is
#: force noise (``noise_force_n``), and past 500 Hz a 1 kHz loop only sees its alias.
MAX_TREMOR_FREQUENCY_HZ = 100.0
#: Largest goal tolerance [m]: within 0.1 m of a goal is everywhere in an abdomen
#: (~0.3 m across) and "reached" says nothing (the shipped scenes use 4-5 mm).
MAX_GOAL_TOLERANCE_M = 0.1
#: Largest tip displacement per hand displacement (surgical robots scale down, 0.2-1).
MAX_MOTION_SCALE = 10.0
#: Largest joint servo stiffness [N m/rad], damping [N m s/rad] and rotor inertia
#: [kg m^2]: 100x, ~300x and 1000x the defaults (1e4, 300, 0.1); beyond them the
#: servo models no robot joint.
MAX_SERVO_KP, MAX_SERVO_KV, MAX_ARMATURE_KGM2 = 1e6, 1e5, 100.0
#: Largest controller threshold :math:`d_{th}` and judge band [m]: an abdomen is ~0.3 m
#: across, so at 1 m every fixture is already active (and every pair in the band)
#: everywhere in the workspace (the paper's thresholds: 0.01-0.10 m).
MAX_DISTANCE_BAND_M = 1.0


def control_character(text: str) -> str | None:
    """The first control character (U+0000-U+001F, U+007F) of ``text``, or None. Names
    holding one are refused: MuJoCo cuts a name at NUL (two organs become one name, or
    none is found), and the others garble logs, file names and terminals.
    """
    return next((c for c in text if ord(c) < 0x20 or ord(c) == 0x7F), None)


def within(value: object, lo: float, hi: float, *, lo_open: bool = False) -> bool:
    """``value`` is a real number (not a bool) in ``[lo, hi]`` (``(lo, hi]`` with
    ``lo_open``); NaN never is.
    """
    if not is_real(value):
        return False
    return bool((lo < value if lo_open else lo <= value) and value <= hi)


def range_text(lo: float, hi: float, *, lo_open: bool = False, unit: str = "") -> str:
    """``"a number in [lo, hi] [unit]"`` (``(lo, hi]`` with ``lo_open``)."""
    units = f" [{unit}]" if unit else ""
    if math.isinf(hi):
        return f"a number {'>' if lo_open else '>='} {lo:g}{units}"
    return f"a number in {'(' if lo_open else '['}{lo:g}, {hi:g}]{units}"


def check_range(
    value: object, what: str, lo: float, hi: float, *, lo_open: bool = False, unit: str = ""
) -> float:
    """``value`` as a float if :func:`within` the range, else a :class:`ScenarioError`
    saying ``what`` must be :func:`range_text` and what it got.
    """
    if not within(value, lo, hi, lo_open=lo_open):
        raise ScenarioError(
            f"{what} must be {range_text(lo, hi, lo_open=lo_open, unit=unit)}, got {value!r}"
        )
    return float(value)
