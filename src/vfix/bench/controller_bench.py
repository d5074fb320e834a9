"""Per-cycle cost of every controller on one scene, with mink as an external peer.

The scene: the shipped Panda with its laparoscopic instrument at ``home_q`` (trocar at
``description.trocar_in_base``, tip 0.18 m below it), 5 convex fixtures of 100 faces
(:func:`bench_fixtures`), 4 around the instrument's workspace below the trocar and one
beside the forearm. Every controller runs its own closed loop
(:math:`q \\leftarrow q + \\dot q\\,dt`, dt = 1 ms) along the same smooth tip path that
runs into the fixtures, and each ``step`` is timed with ``perf_counter_ns`` with the
garbage collector disabled, after a warm-up pass (JIT compilation, solver set-up).

Timed: the whole-arm QP filter (8 capsules x 5 fixtures, RCM, limits) with persistent
proxsuite and with the fastest qpsolvers backend (chosen by a short probe of all
installed ones), the APF controller (repulsive, and repulsive + guiding), the placo
controller, and mink's ``solve_ik`` with ``CollisionAvoidanceLimit`` on a MuJoCo model
of the same arm (capsule geoms from the robot description, the fixtures as mesh geoms).
mink has no RCM: its task is the tip position only, so it does strictly less work.

Run ``python -m vfix.bench.controller_bench [--quick] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import gc
import json
import time
from collections.abc import Callable

import mink
import mujoco
import numpy as np
import qpsolvers
from tqdm import tqdm

from vfix.control.registry import make_controller
from vfix.fixtures import Fixture, FixtureSet
from vfix.robot import RobotModel, panda_lap_description

DT_S = 1e-3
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


def tip_path(t: float, p0: np.ndarray, period_s: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """Tip goal [m] and its velocity [m/s] at time ``t`` [s]: a figure-eight dipping
    down, starting at ``p0`` toward +x (into ``organ_a``)."""
    w = 2 * np.pi / period_s
    a = np.array([0.04, 0.035, 0.03])
    p = p0 + a * np.array([np.sin(w * t), np.sin(2 * w * t) / 2, -(1 - np.cos(w * t)) / 2])
    v = a * w * np.array([np.cos(w * t), np.cos(2 * w * t), -np.sin(w * t) / 2])
    return p, v


def _loop(
    step: Callable[[np.ndarray, np.ndarray], np.ndarray],
    robot: RobotModel,
    q0: np.ndarray,
    n_steps: int,
    label: str,
    timed: bool,
) -> np.ndarray:
    """Closed loop along :func:`tip_path`; returns per-step times [ns] if ``timed``."""
    q, times = q0.copy(), np.zeros(n_steps, dtype=np.int64)
    robot.update(q)
    p0 = robot.tip_position()
    was_enabled = gc.isenabled()
    if timed:
        gc.collect()
        gc.disable()
    try:
        for k in tqdm(range(n_steps), desc=label, leave=False, disable=not timed):
            goal, v_goal = tip_path(k * DT_S, p0)
            robot.update(q)
            v_des = v_goal + 20.0 * (goal - robot.tip_position())  # correct drift
            t0 = time.perf_counter_ns()
            qdot = step(q, v_des)
            times[k] = time.perf_counter_ns() - t0
            q = q + qdot * DT_S
    finally:
        if was_enabled:
            gc.enable()
    return times


def _time_controller(name, robot, fixtures, trocar, n_steps, n_warm, **overrides) -> dict:
    controller = make_controller(name, robot, fixtures, trocar, **overrides)
    stats = {"min_distance_m": np.inf, "max_rcm_error_m": 0.0, "constrained_steps": 0}

    def step(q, v):
        out = controller.step(q, v, DT_S)
        d = out.diagnostics
        stats["min_distance_m"] = min(stats["min_distance_m"], d.min_distance_m)
        stats["max_rcm_error_m"] = max(stats["max_rcm_error_m"], d.rcm_error_m)
        stats["constrained_steps"] += out.status.value != "ok"
        return out.qdot

    _loop(step, robot, robot.home_q, n_warm, name, timed=False)
    controller.reset(robot.home_q)
    stats.update(min_distance_m=np.inf, max_rcm_error_m=0.0, constrained_steps=0)
    return _summary(_loop(step, robot, robot.home_q, n_steps, name, timed=True), stats)


def _summary(times_ns: np.ndarray, extra: dict | None = None) -> dict:
    us = times_ns / 1e3
    return {
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        **{k: float(v) for k, v in (extra or {}).items()},
    }


def mink_model(robot: RobotModel, fixtures: FixtureSet) -> mujoco.MjModel:
    """The URDF in MuJoCo with the description's capsules and the fixtures as meshes."""
    desc = robot.description
    spec = mujoco.MjSpec.from_file(str(desc.urdf_path))  # fusestatic="false" in the URDF
    for c in desc.capsules:
        spec.body(c.frame).add_geom(
            name=f"capsule_{c.name}",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[c.radius, 0.0, 0.0],
            fromto=np.concatenate([c.p_from_in_frame, c.p_to_in_frame]),
        )
    for f in fixtures:
        spec.add_mesh(
            name=f"mesh_{f.name}",
            uservert=f.vertices.ravel().tolist(),
            userface=f.triangles.ravel().tolist(),
        )
        # MuJoCo re-centres meshes; a body at the origin keeps them where they belong.
        body = spec.worldbody.add_body(name=f"fixture_{f.name}")
        body.add_geom(
            name=f"fixture_{f.name}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f"mesh_{f.name}"
        )
    return spec.compile()


def _time_mink(robot, fixtures, n_steps, n_warm, solver: str) -> dict:
    model = mink_model(robot, fixtures)
    configuration = mink.Configuration(model)
    task = mink.FrameTask("tool_tip", "body", position_cost=1.0, orientation_cost=0.0)
    joints = [model.joint(j).name for j in range(model.njnt)]
    limits = [
        mink.ConfigurationLimit(model),
        mink.VelocityLimit(model, dict(zip(joints, robot.v_max, strict=True))),
        mink.CollisionAvoidanceLimit(
            model,
            [
                (
                    [f"capsule_{c}" for c in robot.capsule_names],
                    [f"fixture_{f.name}" for f in fixtures],
                )
            ],
            minimum_distance_from_collisions=0.001,
            collision_detection_distance=0.04,
        ),
    ]
    target = np.eye(4)

    def step(q, v):
        configuration.update(q)
        target[:3, 3] = configuration.get_transform_frame_to_world("tool_tip", "body").translation()
        target[:3, 3] += v * DT_S
        task.set_target(mink.SE3.from_matrix(target))
        return mink.solve_ik(configuration, [task], DT_S, solver, damping=1e-6, limits=limits)

    _loop(step, robot, robot.home_q, n_warm, "mink", timed=False)
    return _summary(_loop(step, robot, robot.home_q, n_steps, f"mink ({solver})", timed=True))


def run_controller_bench(json_path: str | None, *, quick: bool = False) -> dict:
    """Time every controller and mink on the bench scene; print a table.

    Args:
        json_path: Where to write the results as JSON, or None.
        quick: 800 timed steps instead of 4000 (the first fixture contact included).

    Returns:
        Medians and 99th percentiles [µs] per controller, e.g. ``qp_step_median_us``,
        ``qp_step_p99_us``, ``qp_fastest_solver``, ``qp_fastest_step_median_us``,
        ``apf_step_median_us``, ``placo_step_median_us``, ``mink_step_median_us``, and a
        ``details`` entry per run (min distance, max RCM error, constrained steps).
    """
    robot = RobotModel(panda_lap_description())
    trocar = robot.description.trocar_in_base
    fixtures = bench_fixtures()
    n_steps, n_warm, n_probe = (800, 50, 150) if quick else (4000, 100, 400)
    details: dict[str, dict] = {}
    run = lambda name, **kw: _time_controller(name, robot, fixtures, trocar, n_steps, n_warm, **kw)  # noqa: E731

    details["qp (proxsuite)"] = run("qp", solver="proxsuite")
    probes = {
        s: _time_controller("qp", robot, fixtures, trocar, n_probe, n_warm, solver=s)["median_us"]
        for s in qpsolvers.available_solvers
    }
    fastest = min(probes, key=probes.get)
    details[f"qp ({fastest})"] = run("qp", solver=fastest)
    details["apf"] = run("apf")
    details["apf-guided"] = run("apf-guided")
    details["placo"] = run("placo")
    mink_solver = "daqp" if "daqp" in qpsolvers.available_solvers else fastest
    details[f"mink ({mink_solver})"] = _time_mink(robot, fixtures, n_steps, n_warm, mink_solver)

    def pick(key: str, stat: str) -> float:
        return details[key][stat]

    result = {
        "qp_step_median_us": pick("qp (proxsuite)", "median_us"),
        "qp_step_p99_us": pick("qp (proxsuite)", "p99_us"),
        "qp_fastest_solver": fastest,
        "qp_fastest_step_median_us": pick(f"qp ({fastest})", "median_us"),
        "qp_fastest_step_p99_us": pick(f"qp ({fastest})", "p99_us"),
        "qp_solver_probe_median_us": probes,
        "apf_step_median_us": pick("apf", "median_us"),
        "apf_step_p99_us": pick("apf", "p99_us"),
        "apf_guided_step_median_us": pick("apf-guided", "median_us"),
        "apf_guided_step_p99_us": pick("apf-guided", "p99_us"),
        "placo_step_median_us": pick("placo", "median_us"),
        "placo_step_p99_us": pick("placo", "p99_us"),
        "mink_solver": mink_solver,
        "mink_step_median_us": pick(f"mink ({mink_solver})", "median_us"),
        "mink_step_p99_us": pick(f"mink ({mink_solver})", "p99_us"),
        "n_steps": n_steps,
        "dt_s": DT_S,
        "details": details,
    }
    _print_table(details, n_steps)
    if json_path is not None:
        with open(json_path, "w") as f:
            json.dump(result, f, indent=2, default=float)
    return result


def _print_table(details: dict[str, dict], n_steps: int) -> None:
    print(f"\ncontroller step, {n_steps} steps at 1 kHz (8 capsules x 5 fixtures x 100 faces)")
    print(f"{'run':<22}{'median µs':>11}{'p99 µs':>10}{'min d mm':>10}{'rcm µm':>9}{'constr.':>9}")
    for name, s in details.items():
        min_d = s.get("min_distance_m", float("nan")) * 1e3
        rcm = s.get("max_rcm_error_m", float("nan")) * 1e6
        n_c = s.get("constrained_steps", float("nan"))
        print(
            f"{name:<22}{s['median_us']:>11.1f}{s['p99_us']:>10.1f}{min_d:>10.2f}{rcm:>9.1f}{n_c:>9.0f}"
        )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="800 steps instead of 4000")
    parser.add_argument("--json", default=None, help="write the results to this file")
    args = parser.parse_args(argv)
    run_controller_bench(args.json, quick=args.quick)


if __name__ == "__main__":
    main()
