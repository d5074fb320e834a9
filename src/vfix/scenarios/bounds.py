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
#: Longest time between two marks of a key position [s]; slowest marking tip speed [m/s]
#: (at 1 mm/s a 0.1 m transit already takes 100 s of simulated time).
MAX_MARKING_TRANSIT_S = 60.0
MIN_MARKING_SPEED_M_S = 1e-3
#: Largest breathing phase magnitude [rad] (one period of sin^2n is pi; larger phases
#: only lose the time's precision).
MAX_PHASE_RAD = 2 * math.pi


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
