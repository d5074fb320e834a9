"""Write panda_lap.urdf from the Franka Panda's published modified-DH table.

Run from the repository root: ``python robots/panda_lap/generate_urdf.py``.
The URDF is the one source of kinematics for Pinocchio and MuJoCo; this script shows
how every number in it was derived (see README.md beside it).

Craig's modified DH: T_{i-1,i} = RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(theta_i) TransZ(d_i).
Since TransZ(d) commutes with RotZ(theta), a URDF joint origin is
xyz = (a, -d sin(alpha), d cos(alpha)), rpy = (alpha, 0, 0), axis z.
"""

from __future__ import annotations

import math
from pathlib import Path

# Franka Emika Panda, modified DH (Craig), as published by the maker.
A_M = [0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088]
D_M = [0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0]
ALPHA_RAD = [0.0, -math.pi / 2, math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, math.pi / 2]
FLANGE_D_M = 0.107
Q_LOWER = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
Q_UPPER = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
V_MAX = [2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100]
EFFORT = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
# Link masses [kg] identified by Gaz et al. (RA-L 2019); inertias are uniform-cylinder
# approximations. Only the simulator's dynamics use them; kinematics do not.
MASS_KG = [4.970684, 0.646926, 3.228604, 3.587895, 1.225946, 1.666555, 0.735522]
# Straight laparoscopic instrument on the flange: an adapter, then the shaft.
ADAPTER_M = 0.05
SHAFT_LENGTH_M = 0.40
SHAFT_RADIUS_M = 0.004
INSTRUMENT_MASS_KG = 0.3


def _f(x: float) -> str:
    # cos(pi/2) leaves 1e-17 residues; they are zeros in the published table.
    x = 0.0 if abs(x) < 1e-12 else float(x)
    return repr(x)


def _inertial(mass: float, length: float = 0.2, radius: float = 0.06) -> str:
    ixx = mass * (3 * radius**2 + length**2) / 12.0
    izz = mass * radius**2 / 2.0
    return (
        f'    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="{_f(mass)}"/>'
        f'<inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(ixx)}" iyz="0" izz="{_f(izz)}"/>'
        "</inertial>\n"
    )


def urdf_text() -> str:
    """The URDF as a string, every number at full precision."""
    out = ['<?xml version="1.0"?>', '<robot name="panda_lap">']
    out.append("  <!-- MuJoCo keeps the fixed-joint tool frames as bodies. -->")
    out.append('  <mujoco><compiler fusestatic="false" discardvisual="false"/></mujoco>')
    out.append('  <link name="panda_link0">\n' + _inertial(2.8) + "  </link>")
    for i in range(7):
        a, d, alpha = A_M[i], D_M[i], ALPHA_RAD[i]
        xyz = (a, -d * math.sin(alpha), d * math.cos(alpha))
        out.append(f'  <link name="panda_link{i + 1}">\n' + _inertial(MASS_KG[i]) + "  </link>")
        out.append(
            f'  <joint name="panda_joint{i + 1}" type="revolute">'
            f'<parent link="panda_link{i}"/><child link="panda_link{i + 1}"/>'
            f'<origin xyz="{" ".join(_f(v) for v in xyz)}" rpy="{_f(alpha)} 0 0"/>'
            f'<axis xyz="0 0 1"/><limit lower="{_f(Q_LOWER[i])}" upper="{_f(Q_UPPER[i])}" '
            f'velocity="{_f(V_MAX[i])}" effort="{_f(EFFORT[i])}"/></joint>'
        )
    fixed = [
        ("panda_link8", "panda_link7", (0.0, 0.0, FLANGE_D_M), None),
        ("shaft_base", "panda_link8", (0.0, 0.0, ADAPTER_M), INSTRUMENT_MASS_KG),
        ("tool_tip", "shaft_base", (0.0, 0.0, SHAFT_LENGTH_M), None),
    ]
    for child, parent, xyz, mass in fixed:
        body = _inertial(mass, SHAFT_LENGTH_M, SHAFT_RADIUS_M) if mass else _inertial(1e-3)
        out.append(f'  <link name="{child}">\n' + body + "  </link>")
        out.append(
            f'  <joint name="{child}_joint" type="fixed"><parent link="{parent}"/>'
            f'<child link="{child}"/><origin xyz="{" ".join(_f(v) for v in xyz)}" '
            'rpy="0 0 0"/></joint>'
        )
    out.append("</robot>")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    path = Path(__file__).with_name("panda_lap.urdf")
    path.write_text(urdf_text())
    print(f"wrote {path}")
