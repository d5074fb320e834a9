"""Parameters of the QP velocity filter, validated at construction."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vfix._numbers import check_numbers, is_count, is_real
from vfix.control._validate import check_capsules, check_flag
from vfix.errors import InvalidInputError

RCM_MODES = ("equality", "band")
#: Smallest ``rcm_fallback_max_m`` [m]: the report gives the distance to 1 nm.
MIN_RCM_FALLBACK_M = 1e-7


@dataclass(frozen=True)
class QPFilterParams:
    r"""Gains and limits of :class:`~vfix.control.qp_filter.QPFilter`.

    Attributes:
        activation_distance_m: :math:`d_i`, a capsule-fixture pair closer than this gets
            a constraint row [m].
        safety_distance_m: :math:`d_s \ge 0`, the distance the damper converges to [m].
        damper_speed_mps: :math:`\xi`, the approach speed allowed at :math:`d_i` [m/s].
        capsules: Names of the capsules to constrain; ``None`` means every capsule
            (whole arm). ``("shaft",)`` constrains the instrument only.
        rcm_mode: ``"equality"`` (:math:`J_r \dot q = -K r`) or ``"band"``
            (:math:`|r + \tau J_r \dot q| \le` ``rcm_band_m``).
        rcm_gain_per_s: :math:`K`, drift correction of the RCM error [1/s].
        rcm_band_m: Half-width of the RCM tolerance band on each lateral axis [m] (band
            mode; the lateral distance stays below sqrt(2) times it).
        rcm_fallback_max_m: Largest predicted lateral RCM error the soft-RCM fallback
            may accept [m], >= 1e-7; beyond it the filter holds.
        insertion_margin_m: The trocar stays this far [m] from both ends of the shaft:
            the tip inside the body, the shaft's base outside it
            (:mod:`vfix.control.constraints.insertion`).
        tracking_weight: Weight of the tip-velocity tracking term.
        tip_filter_hz: Cut-off [Hz] of the first-order low-pass on the tip's commanded
            velocity (0: none). Physiological tremor is 8-12 Hz and surgical teleoperators
            low-pass the master's motion below it; here the same term also smooths what
            the constraints do to the tip where rows enter, leave or switch feature
            (see :attr:`tip_filter_time_s`).
        roll_weight: Weight of the roll-rate term about the shaft.
        rcm_weight: Weight of a soft RCM term that also centres the shaft in band mode.
        damping: Tikhonov regularisation :math:`\lambda \|\dot q\|^2`.
        posture_weight: Weight of the null-space pull toward the home posture.
        posture_gain_per_s: Gain of the posture pull [1/s].
        joint_limit_margin_rad: Distance from a joint limit where the damper stops [rad].
        joint_limit_gain_per_s: Joint-limit damper gain [1/s].
        max_joint_accel_rad_s2: Limit on :math:`|\dot q_k - \dot q_{k-1}| / dt`
            [rad/s^2]. The arm must be able to follow: the Panda's published limits
            are 7.5-20 rad/s^2; at 100 rad/s^2 the simulated wrist servos (12 N m)
            saturated under adversarial commands (RCM error, fixture penetration), and
            at 20 rad/s^2 an operator oscillating at 10 Hz still made them lag the
            shaft 1.1 mm off the trocar (stress seed 3053077280); 15 holds it at 0.85.
        max_approach_decel_mps2: :math:`\alpha_{max}`, the largest deceleration a fixture
            row may ask of its witness point [m/s^2] (braking distance and the smoothness
            of rows entering; see :mod:`vfix.control.constraints.fixture_damper`).
        damper_onset_time_s: :math:`\tau_o`, the margin between a damper's bound and
            the approach may shrink no faster than with this time constant [s] (0: off),
            so a bound that comes down on the arm starts braking it smoothly (the onset
            rows of :mod:`vfix.control.constraints.fixture_damper`).
        brake_share: :math:`\beta \in (0, 1]`, the share of the rate limit a row's
            deceleration budget may count on (the rest is left to the RCM and the other
            rows).
        speed_headroom: In (0, 1]: above this share of its fastest joint's velocity limit
            the operator's tip velocity is limited, so the arm settles near half way
            between it and the limit and the RCM keeps room (1: off;
            :mod:`vfix.control.speed_governor`).
        max_distance_rows: Distance rows the problem is built for, the closest first.
            Every capsule-fixture pair that needs a closest-point (safety) row gets one
            even beyond it (the problem grows with the pairs); the comfort rows (planes,
            sliding speeds) take what the safety rows leave of it.
        broad_phase_m: None (default): every capsule-fixture pair is measured exactly
            each cycle. A distance [m] above ``activation_distance_m``: pairs provably
            farther than it (bounding spheres, :mod:`vfix.distance.broad_phase`) are not
            measured and get no row, which keeps the step short with tens of convex
            pieces (non-convex organs). A pair can then only get a viability row once
            within it: choose it above the braking distance
            :math:`v^2 / (2\alpha)` of the fastest approach the arm will make.
        fixture_velocity: Account for the fixtures' own motion in the dampers (moving
            organs, :class:`~vfix.fixtures.FixtureMotion`); False is the static
            assumption, kept for comparison.
        haptic: Render a proxy force on the master (the velocity the filter removed).
        haptic_stiffness_n_per_m: Spring between commanded and filtered position [N/m].
        haptic_leak_time_s: The spring's offset decays with this time constant [s].
        haptic_max_offset_m: Clamp of the spring's offset [m].
        solver_eps_abs: Absolute tolerance of the QP solver: proxsuite's and those
            qpsolvers backends' that take one (``qp_backends.TOLERANCE_KEYWORDS``);
            daqp and quadprog solve at their own fixed precision.
    """

    activation_distance_m: float = 0.04
    safety_distance_m: float = 0.001
    damper_speed_mps: float = 0.2
    capsules: tuple[str, ...] | None = None
    rcm_mode: str = "equality"
    rcm_gain_per_s: float = 50.0
    rcm_band_m: float = 0.5e-3
    rcm_fallback_max_m: float = 1e-3
    insertion_margin_m: float = 0.01
    tracking_weight: float = 1.0
    tip_filter_hz: float = 6.0
    roll_weight: float = 1e-3
    rcm_weight: float = 0.0
    damping: float = 1e-5
    posture_weight: float = 1e-4
    posture_gain_per_s: float = 1.0
    joint_limit_margin_rad: float = 0.05
    joint_limit_gain_per_s: float = 10.0
    max_joint_accel_rad_s2: float = 15.0
    max_approach_decel_mps2: float = 1.5
    damper_onset_time_s: float = 0.1
    brake_share: float = 0.5
    speed_headroom: float = 0.7
    max_distance_rows: int = 24
    fixture_velocity: bool = True
    haptic: bool = False
    haptic_stiffness_n_per_m: float = 200.0
    haptic_leak_time_s: float = 0.5
    haptic_max_offset_m: float = 0.02
    solver_eps_abs: float = 1e-9
    broad_phase_m: float | None = None

    def __post_init__(self) -> None:
        positive = (
            "activation_distance_m",
            "damper_speed_mps",
            "rcm_gain_per_s",
            "rcm_band_m",
            "rcm_fallback_max_m",
            "insertion_margin_m",
            "tracking_weight",
            "joint_limit_gain_per_s",
            "max_joint_accel_rad_s2",
            "max_approach_decel_mps2",
            "brake_share",
            "speed_headroom",
            "haptic_leak_time_s",
            "haptic_max_offset_m",
            "solver_eps_abs",
        )
        non_negative = (
            "safety_distance_m",
            "roll_weight",
            "rcm_weight",
            "damping",
            "posture_weight",
            "posture_gain_per_s",
            "joint_limit_margin_rad",
            "haptic_stiffness_n_per_m",
            "tip_filter_hz",
            "damper_onset_time_s",
        )
        check_numbers(self, "QPFilterParams", positive=positive, non_negative=non_negative)
        if self.safety_distance_m >= self.activation_distance_m:
            raise InvalidInputError(
                "QPFilterParams: safety_distance_m must be below activation_distance_m "
                f"({self.safety_distance_m} >= {self.activation_distance_m})"
            )
        if self.speed_headroom > 1.0:
            raise InvalidInputError(
                f"QPFilterParams.speed_headroom must be in (0, 1], got {self.speed_headroom!r}"
            )
        if self.brake_share > 1.0:
            raise InvalidInputError(
                f"QPFilterParams.brake_share must be in (0, 1], got {self.brake_share!r}"
            )
        if self.rcm_fallback_max_m < MIN_RCM_FALLBACK_M:
            # Reported to 1 nm (6 decimals of mm); 1e-12 m read "0.000000 mm off" every cycle.
            raise InvalidInputError(
                f"QPFilterParams.rcm_fallback_max_m must be >= {MIN_RCM_FALLBACK_M} m (0.1 µm), "
                f"got {self.rcm_fallback_max_m!r}"
            )
        corner_m = math.sqrt(2.0) * self.rcm_band_m
        if self.rcm_mode == "band" and corner_m >= self.rcm_fallback_max_m:
            raise InvalidInputError(
                "QPFilterParams.rcm_band_m * sqrt(2) (the band's corner) must be < "
                f"rcm_fallback_max_m = {self.rcm_fallback_max_m!r} m, got rcm_band_m = "
                f"{self.rcm_band_m!r} m: beyond that the shaft is reported off the trocar"
            )
        if self.rcm_mode not in RCM_MODES:
            raise InvalidInputError(
                f"QPFilterParams.rcm_mode must be one of {RCM_MODES}, got {self.rcm_mode!r}"
            )
        rows = self.max_distance_rows
        if not (is_count(rows) and rows >= 1):
            raise InvalidInputError(
                "QPFilterParams.max_distance_rows must be an int >= 1, "
                f"got {self.max_distance_rows!r}"
            )
        bp = self.broad_phase_m
        if bp is not None and not (
            is_real(bp) and np.isfinite(bp) and bp > self.activation_distance_m
        ):
            raise InvalidInputError(
                "QPFilterParams.broad_phase_m must be None or a finite number above "
                f"activation_distance_m = {self.activation_distance_m} [m], got {bp!r}"
            )
        check_capsules(self.capsules, "QPFilterParams")
        check_flag(self.haptic, "QPFilterParams.haptic")
        check_flag(self.fixture_velocity, "QPFilterParams.fixture_velocity")
        if self.damping + self.posture_weight <= 0:
            raise InvalidInputError(
                "QPFilterParams: damping + posture_weight must be > 0 "
                "(the QP needs a positive definite cost)"
            )

    @property
    def tip_filter_time_s(self) -> float:
        r""":math:`\tau = 1 / (2\pi f_c)` of ``tip_filter_hz`` [s] (0 without the filter)."""
        return 1.0 / (2.0 * np.pi * self.tip_filter_hz) if self.tip_filter_hz > 0 else 0.0
