"""The adversarial surgeon: goal sequences that try to break a fixture.

An episode's task time is split into 1-3 slots, each one *move* against a random fixture
(:data:`MOVES`), all goals clipped into the instrument's reach
(:meth:`Workspace.reach <vfix.stress.workspace.Workspace.reach>`); goals inside fixtures are
kept on purpose (a correct controller stops at the boundary):

=============  =========================================================================
move           what the hand does
=============  =========================================================================
``ram``        straight through the fixture to a point beyond it, the set point faster
               than the speed clamp (the command saturates at ``max_speed_m_s``)
``slide_edge`` onto a hull edge facing the trocar, pressed 2-10 mm in, slid along it
               and back
``vertex``     to a hull vertex from outside, then 10-40 % of the way to the centroid
``oscillate``  across a face, 2-8 mm out and in, at 2-10 Hz
``inside``     slowly to a goal inside the fixture, held there
``reversal``   toward the inside at full speed, the set point snapping back 2-4 times
``sweep``      sideways straight across the fixture
``gap``        down between two fixtures (only with two or more organ fixtures)
``swing``      a tip goal that swings a link into the arm obstacle (only with one)
=============  =========================================================================

The hand itself is random too: speed clamp 0.05-0.25 m/s, stiffness 60-250 N/m, damping
ratio 0.4-1, tracking gain 10-30 1/s, sometimes tremor (<= 1 mm, 8-12 Hz) and force
noise (<= 0.5 N), 15 % of episodes in velocity mode.
"""

from __future__ import annotations

import math

import numpy as np

from vfix.distance import DistanceEngine
from vfix.fixtures import Fixture, FixtureSet
from vfix.robot import solve_tip_ik
from vfix.scenarios.schema import OperatorDef
from vfix.sim.operator import Goal, OperatorParams
from vfix.stress.workspace import Workspace

MOVES = ("ram", "slide_edge", "vertex", "oscillate", "inside", "reversal", "sweep", "gap")
ARM_OBSTACLE_FIXTURE = "vf_arm_obstacle"
_Goals = list[tuple[np.ndarray, float]]


def _facing(fixture: Fixture, trocar: np.ndarray) -> np.ndarray:
    """Indices of the hull faces that face the trocar (reachable from above)."""
    h = fixture.hull
    centres = h.vertices[h.triangles].mean(axis=1)
    faces = np.flatnonzero(np.sum(h.normals * (trocar - centres), axis=1) > 0.0)
    return faces if faces.size else np.arange(len(h.triangles))


def _interior(rng: np.random.Generator, f: Fixture) -> np.ndarray:
    h = f.hull
    return h.centroid + rng.uniform(0.0, 0.6) * (
        h.vertices[rng.integers(len(h.vertices))] - h.centroid
    )


def _ram(rng, ws, f, p, t0, t1, vmax) -> _Goals:
    goal = p + (_interior(rng, f) - p) * rng.uniform(1.0, 1.5)
    t = t0 + min(np.linalg.norm(goal - p) / (vmax * rng.uniform(1.0, 3.0)), 0.8 * (t1 - t0))
    return [(goal, t)]


def _slide_edge(rng, ws, f, p, t0, t1, vmax) -> _Goals:
    h, faces = f.hull, set(_facing(f, ws.trocar).tolist())
    edges = [e for e, (a, b) in enumerate(h.edge_faces) if a in faces or b in faces]
    e = int(rng.choice(edges))
    i, j = h.edges[e]
    n = h.normals[h.edge_faces[e]].sum(axis=0)
    n /= np.linalg.norm(n)
    a = h.vertices[i] + 0.2 * (h.vertices[j] - h.vertices[i])
    b = h.vertices[i] + 0.8 * (h.vertices[j] - h.vertices[i])
    push = rng.uniform(0.002, 0.01) * n
    span = t1 - t0
    return [(a + 0.015 * n, t0 + 0.3 * span), (a - push, t0 + 0.45 * span),
            (b - push, t0 + 0.75 * span), (a - push, t1)]  # fmt: skip


def _vertex(rng, ws, f, p, t0, t1, vmax) -> _Goals:
    h = f.hull
    k = int(rng.choice(h.triangles[_facing(f, ws.trocar)].ravel()))
    v, c = h.vertices[k], h.centroid
    out = v + rng.uniform(0.005, 0.02) * (
        (v - c) / np.linalg.norm(v - c) + 0.5 * rng.normal(size=3)
    )
    span = t1 - t0
    return [(out, t0 + 0.4 * span), (v + rng.uniform(0.1, 0.4) * (c - v), t0 + 0.55 * span)]


def _oscillate(rng, ws, f, p, t0, t1, vmax) -> _Goals:
    h = f.hull
    face = int(rng.choice(_facing(f, ws.trocar)))
    w = rng.dirichlet(np.ones(3))
    s, n = w @ h.vertices[h.triangles[face]], h.normals[face]
    amplitude, half_period = rng.uniform(0.002, 0.008), 0.5 / rng.uniform(2.0, 10.0)
    t = t0 + 0.3 * (t1 - t0)
    goals, sign = [(s + 0.01 * n, t)], -1.0
    while t + half_period <= t1:
        t += half_period
        goals.append((s + sign * amplitude * n, t))
        sign = -sign
    return goals


def _inside(rng, ws, f, p, t0, t1, vmax) -> _Goals:
    return [(_interior(rng, f), t0 + rng.uniform(0.3, 0.9) * (t1 - t0))]


def _reversal(rng, ws, f, p, t0, t1, vmax) -> _Goals:
    x, n = _interior(rng, f), int(rng.integers(2, 5))
    goals, t, dt = [], t0, (t1 - t0) / n
    for _ in range(n):
        t += dt * rng.uniform(0.5, 1.0)
        goals += [(x, t), (p, t)]  # same time: the set point snaps back
    return goals


def _sweep(rng, ws, f, p, t0, t1, vmax) -> _Goals:
    h = f.hull
    phi = rng.uniform(0.0, 2 * math.pi)
    d = np.array([math.cos(phi), math.sin(phi), 0.0])
    width = float(np.max(np.linalg.norm(h.vertices - h.centroid, axis=1))) + 0.015
    span = t1 - t0
    return [(h.centroid + width * d, t0 + 0.4 * span), (h.centroid - width * d, t1)]


def _gap(rng, ws, f, g, p, t0, t1) -> _Goals:
    m = (f.hull.centroid + g.hull.centroid) / 2
    up = (ws.trocar - m) / np.linalg.norm(ws.trocar - m)
    span = t1 - t0
    return [(m + 0.03 * up, t0 + 0.4 * span), (m, t0 + 0.6 * span), (m - 0.03 * up, t1)]


def _swing(rng, ws, obstacle: Fixture, t0, t1) -> _Goals:
    """The tip goal, of 8 around the cone, whose IK pose brings the arm closest to the
    obstacle; gone to fast, back, and again.
    """
    engine = DistanceEngine(FixtureSet([obstacle]), backend="brute")
    best, best_d = ws.tip0, math.inf
    for phi in np.arange(8) * math.pi / 4 + rng.uniform(0, math.pi / 4):
        theta = rng.uniform(0.3, 0.6)
        d = np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), -1.0])
        goal = ws.reach(ws.trocar + rng.uniform(0.15, 0.25) * d / np.linalg.norm(d))
        q = solve_tip_ik(ws.robot, goal, ws.trocar, ws.home_q, tolerance_m=1e-6).q
        ws.robot.update(q)
        dist = float(engine.query(ws.robot.capsule_segments(), ws.capsule_radii).distance.min())
        if dist < best_d:
            best, best_d = goal, dist
    span = t1 - t0
    return [(best, t0 + 0.35 * span), (ws.tip0, t0 + 0.6 * span), (best, t1)]


_MOVE_FUNCTIONS = {
    "ram": _ram, "slide_edge": _slide_edge, "vertex": _vertex, "oscillate": _oscillate,
    "inside": _inside, "reversal": _reversal, "sweep": _sweep,
}  # fmt: skip


def _hand(rng: np.random.Generator) -> OperatorParams:
    stiffness, mass = rng.uniform(60.0, 250.0), 0.5
    return OperatorParams(
        mass_kg=mass,
        damping_ns_per_m=2 * rng.uniform(0.4, 1.0) * math.sqrt(stiffness * mass),
        stiffness_n_per_m=stiffness,
        tracking_gain_per_s=rng.uniform(10.0, 30.0),
        max_speed_m_s=rng.uniform(0.05, 0.25),
        tremor_amplitude_m=rng.uniform(0.0, 1e-3) if rng.uniform() < 0.5 else 0.0,
        tremor_frequency_hz=rng.uniform(8.0, 12.0),
        noise_force_n=rng.uniform(0.0, 0.5) if rng.uniform() < 0.5 else 0.0,
        mode="velocity" if rng.uniform() < 0.15 else "position",
    )


def adversarial_operator(
    rng: np.random.Generator, ws: Workspace, fixtures: list[Fixture], duration_s: float
) -> tuple[OperatorDef, tuple[str, ...]]:
    """The hand and its goals for one episode, and the names of its moves.

    Args:
        rng: The episode's generator (advanced).
        ws: The workspace (trocar, start tip, reach).
        fixtures: The episode's fixtures; one named :data:`ARM_OBSTACLE_FIXTURE` is the
            arm obstacle, the others are on organs.
        duration_s: Task duration [s].
    """
    hand = _hand(rng)
    organ_fixtures = [f for f in fixtures if f.name != ARM_OBSTACLE_FIXTURE]
    obstacle = next((f for f in fixtures if f.name == ARM_OBSTACLE_FIXTURE), None)
    n_moves = int(rng.integers(1, 4))
    slot = duration_s / n_moves
    goals: list[Goal] = []
    names: list[str] = []
    p = ws.tip0
    for k in range(n_moves):
        t0, t1 = k * slot, (k + 1) * slot * 0.95
        if obstacle is not None and (not organ_fixtures or k == 0 or rng.uniform() < 0.3):
            name, steps = "swing", _swing(rng, ws, obstacle, t0, t1)
        else:
            moves = MOVES if len(organ_fixtures) >= 2 else MOVES[:-1]
            name = str(rng.choice(moves))
            f = organ_fixtures[int(rng.integers(len(organ_fixtures)))]
            if name == "gap":
                g = next(x for x in rng.permutation(organ_fixtures) if x is not f)
                steps = _gap(rng, ws, f, g, p, t0, t1)
            else:
                steps = _MOVE_FUNCTIONS[name](rng, ws, f, p, t0, t1, hand.max_speed_m_s)
        for position, t in steps:
            p = ws.reach(position)
            goals.append(Goal(p, float(max(t, goals[-1].t_s if goals else 0.0))))
        names.append(name)
    return OperatorDef(hand, tuple(goals), goal_tolerance_m=0.005), tuple(names)
