"""What the paper does not give (gains, merge radius, hand, ...) and how each was chosen
for ``paper_manipulations.py``; the sign readings of both forces; the master's saturation.
"""

from __future__ import annotations

import math


def parameters_section(config: dict) -> list[str]:
    """The parameters the paper does not give and how each was chosen; the sign readings."""
    op, fdef, d_th = config["operator"], config["fixture_def"], config["threshold_m"]
    lam, gam, limit = config["repulsive_gain"], config["gain"], config["max_force_n"]
    zeta = op.damping_ns_per_m / (2 * math.sqrt(op.stiffness_n_per_m * op.mass_kg))
    per_speed = gam * (4 / d_th - 1 / d_th) / (d_th / 4)
    return [
        "## What the paper does not give, and how it was chosen here",
        "",
        "| parameter | paper | here | how it was chosen |",
        "|---|---|---|---|",
        f'| repulsive gain lambda | "a scaling factor", no value | {lam:g} N m^3 | '
        f"{lam * (4 / d_th - 1 / d_th) * (4 / d_th) ** 2:.1f} N on P1 at d_th/4 = "
        f"{250 * d_th:g} mm, the convention of every shipped scene (scales with d_th^3) |",
        f'| guiding gain gamma | "also a scaling factor", no value | {gam:g} N m s | the '
        f"guiding force per m/s of tangential speed at d_th/4 is {per_speed:.0f} N s/m, "
        f"above the hand's damping ({op.damping_ns_per_m:g} N s/m), so it can carry the "
        "hand along; the sweep below shows the effect of the choice |",
        f'| merge radius | "a threshold value, which can be adjusted" | '
        f"{1e3 * fdef.merge_radius_m:g} mm | vfix's default: above a key position's scatter "
        f"({1e3 * fdef.cluster_radius_m:g} mm + noise), far below the key positions' "
        "spacing, so each key position becomes one key point |",
        f"| hand | a person on an Omega 7 | mass {op.mass_kg:g} kg, intent spring "
        f"{op.stiffness_n_per_m:g} N/m, damping {op.damping_ns_per_m:g} N s/m (damping "
        f"ratio {zeta:.2f}), tracking {op.tracking_gain_per_s:g} /s, speed limit "
        f"{op.max_speed_m_s:g} m/s, force noise {op.noise_force_n:g} N, tremor "
        f"{1e3 * op.tremor_amplitude_m:g} mm at {op.tremor_frequency_hz:g} Hz | vfix's "
        "simulated hand (`vfix.sim.operator`) on a minimum-jerk straight line; not fitted "
        "to any person; it does not adapt to the forces as a surgeon would |",
        f"| inflation | 1.1 or 1.2 | x{fdef.inflation:g} | between the paper's two values |",
        f"| marks | about 60 at 4 key positions | {fdef.n_points}, scatter "
        f'{1e3 * fdef.cluster_radius_m:g} mm, noise {1e3 * fdef.noise_m:g} mm | "the surgeon '
        'can repeatedly mark several points": scatter and noise are guesses |',
        f"| master force limit | not given | {limit:g} N | `APFParams.max_force_n`'s default |",
        f"| scene geometry | Figs. 2-3, no numbers | one {config['organ_mm']} mm box, trocar "
        f"{config['trocar_above_mm']:.0f} mm above its top, a {config['pass_mm']:.0f} mm "
        "straight pass | chosen so that the tip runs toward the fixture and along it |",
        "",
        "**The guiding force's sign.** The paper prints "
        "F_g = -gamma (1/d - 1/d_th) (1/d^3) (V_P1 x D x -D); with gamma > 0 the leading "
        "minus makes the force oppose the tangential motion, i.e. brake the instrument as "
        'it passes the fixture, while the text says the force "can guide the surgical '
        "instrument to bypass the virtual fixture ... and move towards its original "
        "goal\". `apf-guided` implements the text's reading: F_g along (V_P1 x D) x (-D), "
        "the tangential part of the motion (`vfix/control/apf_forces.py`, docstring). "
        "Taken literally, the printed formula is a brake on the motion along the fixture, "
        "not a guide (not run here: vfix's force law takes gamma >= 0 only).",
        "",
        "**The repulsive force's sign.** The paper prints F_r = grad E_P = -lambda (1/d - "
        "1/d_th) (1/d^2) grad D. With grad D read literally as the gradient of d = |P1S| at "
        "P1, -D/d, that force points toward the fixture. vfix implements F_r = -grad E_P, "
        "away from the fixture, i.e. it reads grad D as the unit vector D/d "
        "(`vfix/control/apf_forces.py`).",
        "",
        f"**Peak master force.** The master force saturates at {limit:g} N "
        "(`APFParams.max_force_n`). Where the table says 'limit', the peak is that limit, "
        "not the force law's; the 'raw peak' column is the unsaturated |F_r/k + F_g/k| at "
        "the tip (replayed), mean over seeds.",
    ]
