r"""Per-cycle cost of every controller on one scene, with mink as an external peer.

The scene: the shipped Panda with its laparoscopic instrument at ``home_q`` (trocar at
``description.trocar_in_base``, tip 0.18 m below it), 5 convex fixtures of 100 faces
(:func:`bench_fixtures`), 4 around the instrument's workspace below the trocar and one
beside the forearm. Every controller runs its own closed loop along the same smooth tip
path that runs into the fixtures (:mod:`vfix.bench.closed_loop`), each ``step`` timed
with ``perf_counter_ns`` with the garbage collector disabled, after a warm-up pass (JIT
compilation, solver set-up). The timed steps run in :data:`ROUNDS` round-robin chunks
over all the peers, so that a slow spell of the host falls on every one of them; a last,
untimed pass judges every step (minimum distance of every capsule by brute force,
lateral RCM error from vfix's kinematics).

Timed: the whole-arm QP filter (8 capsules x 5 fixtures, RCM, limits) with daqp (the
default), the same with every fixture breathing (moved each step,
:func:`breathing_motions`), the same among 31 convex pieces of two non-convex organs
(:mod:`vfix.bench.piece_fixtures`), without and with the broad phase
(``QPFilterParams.broad_phase_m``), with persistent proxsuite, and with the fastest other
qpsolvers backend (chosen by a short probe of the installed ones), the APF controller
(repulsive, and repulsive + guiding), the placo controller (without and with its
min-distance diagnostic, a second coal pass), and mink's ``solve_ik`` with
``CollisionAvoidanceLimit`` on a MuJoCo model of the same arm (capsule geoms from the
robot description, the fixtures as mesh geoms).
mink has no RCM: its task is the tip position only, so it does strictly less work.

Run ``python -m vfix.bench.controller_bench [--quick] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import json

import mink
import mujoco
import numpy as np
import qpsolvers

from vfix.bench.closed_loop import DT_S, ClosedLoop, Judge, time_in_rounds
from vfix.bench.piece_fixtures import bench_pieces
from vfix.control.controller import ControlStatus
from vfix.control.registry import make_controller
from vfix.fixtures import AT_REST, Fixture, FixtureSet
from vfix.robot import RobotModel, panda_lap_description
from vfix.sim.scene_spec import robot_spec

#: The pieces case's broad phase [m]: pairs farther than this get no row (the bench path's
#: tip moves at <= 0.15 m/s: a braking distance of 7.5 mm at the 1.5 m/s^2 budget).
PIECES_BROAD_PHASE_M = 0.15
#: The timed steps run in this many round-robin chunks (:mod:`vfix.bench.closed_loop`).
ROUNDS = 8
_FIXTURES = (  # name, centre [m], semi-axes [m]
    ("organ_a", (0.51, 0.00, 0.11), (0.030, 0.030, 0.030)),
    ("organ_b", (0.40, 0.06, 0.08), (0.030, 0.025, 0.030)),
    ("organ_c", (0.41, -0.065, 0.13), (0.025, 0.030, 0.030)),
    ("organ_d", (0.45, 0.00, 0.02), (0.040, 0.040, 0.035)),
    ("near_arm", (0.25, 0.13, 0.62), (0.050, 0.040, 0.050)),
)


def bench_fixtures(n_points: int = 52) -> FixtureSet:
    """5 ellipsoidal hulls of ``2 n_points - 4`` faces (100 by default) [m], base frame."""
    i = np.arange(n_points) + 0.5
    polar, azimuth = np.arccos(1 - 2 * i / n_points), np.pi * (1 + 5**0.5) * i
    unit = np.stack(
        [np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth), np.cos(polar)], 1
    )  # a Fibonacci sphere: every point is a hull vertex
    return FixtureSet(
        Fixture.from_points(
            np.asarray(c) + unit * np.asarray(a), merge_radius=1e-4, inflation=1.0, name=name
        )
        for name, c, a in _FIXTURES
    )


def breathing_motions(fixtures: FixtureSet, n_steps: int) -> list[dict]:
    """Per step, name -> FixtureMotion moving every fixture as if breathing: 10 mm
    along z at 0.25 Hz on Lujan's profile, rocking 3 degrees about x through its centroid.
    """
    from vfix.scenarios.organ_motion import OrganMotionDef

    models = [
        (f.name, OrganMotionDef("breathing", amplitude_m=0.01, angle_rad=0.05,
                                pivot_m=f.hull.centroid))
        for f in fixtures
    ]  # fmt: skip
    return [{name: m.motion_at(k * DT_S) for name, m in models} for k in range(n_steps)]


def _controller_case(label, name, robot, fixtures, judge, n_steps, moving=False, **overrides):
    """A :class:`ClosedLoop` of controller ``name`` on ``fixtures``, counting its
    constrained and fallback steps.
    """
    trocar = robot.description.trocar_in_base
    controller = make_controller(name, robot, fixtures, trocar, **overrides)
    counts = {"constrained_steps": 0, "fallback_steps": 0}
    # Moving fixtures: each step first moves them (FixtureSet.set_motions, timed too: a
    # loop that moves organs pays it), then the controller re-places its geometry.
    motions = breathing_motions(fixtures, n_steps) if moving else None
    cycle = [0]

    def step(q, v):
        if motions is not None:
            fixtures.set_motions(motions[cycle[0] % len(motions)])
            cycle[0] += 1
        out = controller.step(q, v, DT_S)
        counts["constrained_steps"] += out.status is not ControlStatus.OK
        counts["fallback_steps"] += out.status.is_fallback
        return out.qdot

    def reset():
        controller.reset(robot.home_q)
        counts.update(constrained_steps=0, fallback_steps=0)
        cycle[0] = 0
        if motions is not None:  # every pass starts at rest
            fixtures.set_motions({f.name: AT_REST for f in fixtures})

    return ClosedLoop(label, robot, step, reset, judge, counts)


def _summary(times_ns: np.ndarray, loop: ClosedLoop) -> dict:
    us = times_ns / 1e3
    out = {"median_us": np.median(us), "p99_us": np.percentile(us, 99), **loop.counts}
    out.update(min_distance_m=loop.min_distance_m, max_rcm_error_m=loop.max_rcm_error_m)
    return {k: float(v) if np.isfinite(v) else None for k, v in out.items()}  # strict JSON


def mink_model(robot: RobotModel, fixtures: FixtureSet) -> mujoco.MjModel:
    """The URDF in MuJoCo with the description's capsules and the fixtures as meshes."""
    desc = robot.description
    spec = robot_spec(desc)
    for c in desc.capsules:
        spec.body(c.frame).add_geom(
            name=f"capsule_{c.name}",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[c.radius, 0.0, 0.0],
            fromto=np.concatenate([c.p_from_in_frame, c.p_to_in_frame]),
        )
    for f in fixtures:
        vertices, faces = f.vertices.ravel().tolist(), f.triangles.ravel().tolist()
        spec.add_mesh(name=f"mesh_{f.name}", uservert=vertices, userface=faces)
        # MuJoCo re-centres meshes; a body at the origin keeps them where they belong.
        body = spec.worldbody.add_body(name=f"fixture_{f.name}")
        body.add_geom(
            name=f"fixture_{f.name}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"mesh_{f.name}"
        )
    return spec.compile()


def _mink_case(label, robot, fixtures, judge, solver: str) -> ClosedLoop:
    model = mink_model(robot, fixtures)
    configuration = mink.Configuration(model)
    tip = robot.description.tip_frame  # a body: fusestatic="false" keeps tool frames
    task = mink.FrameTask(tip, "body", position_cost=1.0, orientation_cost=0.0)
    joints = [model.joint(j).name for j in range(model.njnt)]
    capsules = [f"capsule_{c}" for c in robot.capsule_names]
    pairs = [(capsules, [f"fixture_{f.name}" for f in fixtures])]
    limits = [  # the QP filter's distances: 1 mm safety, 4 cm activation
        mink.ConfigurationLimit(model),
        mink.VelocityLimit(model, dict(zip(joints, robot.v_max, strict=True))),
        mink.CollisionAvoidanceLimit(model, pairs, 0.85, 0.001, 0.04),
    ]
    target = np.eye(4)

    def step(q, v):
        configuration.update(q)
        p_tip = configuration.get_transform_frame_to_world(tip, "body").translation()
        target[:3, 3] = p_tip + v * DT_S
        task.set_target(mink.SE3.from_matrix(target))
        return mink.solve_ik(configuration, [task], DT_S, solver, damping=1e-6, limits=limits)

    return ClosedLoop(label, robot, step, lambda: None, judge)


def run_controller_bench(
    json_path: str | None, *, quick: bool = False, profile: bool = False
) -> dict:
    """Time every controller and mink on the bench scene; print a table.

    Args:
        json_path: Where to write the results as JSON, or None.
        quick: 800 timed steps instead of 4000 (the first fixture contact included).
        profile: Also time the QP step's parts one by one (``profile`` key,
            :mod:`vfix.bench.step_profile`) and print them.

    Returns:
        Medians and 99th percentiles [µs] per controller, e.g. ``qp_step_median_us``,
        ``qp_step_p99_us`` (daqp, the default), ``qp_proxsuite_step_median_us``,
        ``qp_qpsolvers_step_median_us`` (the fastest other backend, ``qp_qpsolvers_solver``),
        ``apf_step_median_us``, ``placo_step_median_us``, ``mink_step_median_us``, and a
        ``details`` entry per run: the judged minimum distance [m] (every capsule, brute
        force) and maximum lateral RCM error [m], and the controller's count of
        constrained and fallback steps.
    """
    robot = RobotModel(panda_lap_description())
    fixtures = bench_fixtures()
    n_steps, n_warm, n_probe = (800, 50, 150) if quick else (4000, 100, 400)
    judge = Judge(robot, fixtures)
    # Moving fixtures on their own set (the others stay at rest whatever the order).
    moving = bench_fixtures()
    # Non-convex organs: 31 convex pieces (vfix.bench.piece_fixtures), their own judge.
    pieces = bench_pieces(fixtures)
    pieces_judge = Judge(robot, pieces)

    def case(label, name, on=fixtures, by=judge, **overrides) -> ClosedLoop:
        return _controller_case(label, name, robot, on, by, n_steps, **overrides)

    others = [s for s in qpsolvers.available_solvers if s not in ("daqp", "proxqp")]
    probes = {}
    for s in others:  # a short probe picks the fastest other backend, timed on its own
        times = time_in_rounds([case(s, "qp", solver=s)], n_probe, n_warm, 1, judged=False)
        probes[s] = float(np.median(times[0])) / 1e3
    fastest = min(probes, key=probes.get)
    mink_solver = "daqp" if "daqp" in qpsolvers.available_solvers else fastest
    loops = [
        case("qp (daqp)", "qp"),
        case("qp (moving fixtures)", "qp", moving, Judge(robot, moving), moving=True),
        case(f"qp ({len(pieces)} pieces)", "qp", pieces, pieces_judge),
        case(f"qp ({len(pieces)} pieces, broad phase)", "qp", pieces, pieces_judge,
             broad_phase_m=PIECES_BROAD_PHASE_M),
        case("qp (proxsuite)", "qp", solver="proxsuite"),
        case(f"qp ({fastest}, qpsolvers)", "qp", solver=fastest),
        case("apf", "apf"),
        case("apf-guided", "apf-guided"),
        # placo's min-distance diagnostic is a second coal pass over every pair: apart.
        case("placo", "placo", compute_min_distance=False),
        case("placo (+diagnostics)", "placo"),
        _mink_case(f"mink ({mink_solver})", robot, fixtures, judge, mink_solver),
    ]  # fmt: skip
    times = time_in_rounds(loops, n_steps, n_warm, ROUNDS)
    details = {loop.label: _summary(t, loop) for loop, t in zip(loops, times, strict=True)}

    stats = ("median", "p99")
    runs = {
        "qp": "qp (daqp)",
        "qp_moving": "qp (moving fixtures)",
        "qp_pieces": f"qp ({len(pieces)} pieces)",
        "qp_pieces_broad_phase": f"qp ({len(pieces)} pieces, broad phase)",
        "qp_proxsuite": "qp (proxsuite)",
        "qp_qpsolvers": f"qp ({fastest}, qpsolvers)",
        "apf": "apf",
        "apf_guided": "apf-guided",
        "placo": "placo",
        "placo_diagnostics": "placo (+diagnostics)",
        "mink": f"mink ({mink_solver})",
    }
    result = {f"{k}_step_{s}_us": details[r][f"{s}_us"] for k, r in runs.items() for s in stats}
    result.update(qp_qpsolvers_solver=fastest, qp_solver_probe_median_us=probes)
    result.update(mink_solver=mink_solver, n_steps=n_steps, dt_s=DT_S, details=details)
    _print_table(details, n_steps)
    if profile:
        from vfix.bench.step_profile import format_profile, profile_qp_step

        result["profile"] = profile_qp_step(robot, fixtures, n_steps, n_warm)
        print("\nqp step, part by part (medians over the same loop):")
        print(format_profile(result["profile"]))
    if json_path is not None:
        with open(json_path, "w") as f:
            json.dump(result, f, indent=2, default=float)
    return result


def _print_table(details: dict[str, dict], n_steps: int) -> None:
    print(f"\ncontroller step, {n_steps} steps at 1 kHz (8 capsules x 5 fixtures x 100 faces)")
    print("min d, rcm: judged after every step (brute-force distances, vfix kinematics)")
    head = ("run", "median µs", "p99 µs", "min d mm", "rcm µm", "constr.", "fallback")
    print(f"{head[0]:<22}" + "".join(f"{h:>10}" for h in head[1:]))
    for name, s in details.items():
        min_d, rcm, n_c, n_hold = (
            float("nan") if s.get(k) is None else s[k]
            for k in ("min_distance_m", "max_rcm_error_m", "constrained_steps", "fallback_steps")
        )
        cells = (s["median_us"], s["p99_us"], min_d * 1e3, rcm * 1e6)
        print(
            f"{name:<22}" + "".join(f"{c:>10.1f}" for c in cells) + f"{n_c:>10.0f}{n_hold:>10.0f}"
        )


def main(argv: list[str] | None = None) -> None:
    """Command line of the controller benchmark (``--quick``, ``--json FILE``,
    ``--profile``): runs :func:`run_controller_bench`.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="800 steps instead of 4000")
    parser.add_argument("--json", default=None, help="write the results to this file")
    parser.add_argument("--profile", action="store_true", help="the QP step part by part")
    args = parser.parse_args(argv)
    run_controller_bench(args.json, quick=args.quick, profile=args.profile)


if __name__ == "__main__":
    main()
