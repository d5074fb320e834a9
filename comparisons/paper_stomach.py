"""The paper's stomach scene (Figs. 15-17): lesion among vulnerable organs, d_th = 1 cm.

Tang, Cao, Pan (2013), "Simulation experiments and results": surgical actions on a stomach
lesion (a semitransparent sphere) with vulnerable organs near it, protected by a marked
fixture; "whenever the surgical instrument gets too close to the virtual fixture (the
distance threshold is set to 1 cm in this experiment), the virtual assistive forces
prevent it from touching the organ and guide the surgical instrument around the virtual
fixture ... And the master device gives real-time feedback to the user." Its Figs. 15-17
are screenshots (platform, fixture generation, instrument at the fixture) and it plots
no force or distance for this scene: here MuJoCo renders stand in for them, with
trajectory, force and distance plots in the layout of its Figs. 12-14.

- Scene ``scenarios/stomach.toml``: liver, spleen, pancreas marked in the loop before the
  task, the gallbladder's fixture joins at t = 2 s; the hand goes onto the lesion, toward
  the gallbladder (a goal inside its fixture), back, toward the spleen, back. Coverage
  is one of the claims measured.
- Controllers ``apf``, ``apf-guided`` (the text's sign of the guiding force, see
  ``vfix.control.apf_forces``) and ``qp`` (whole-arm QP filter, renders no force), over
  5 seeds (marking noise, hand noise and tremor).
- Guiding gain (the paper gives none): the scene's 1e-4 N m s, i.e. 12 N s/m of guiding
  force per m/s of tangential speed at d_th / 4, above the hand's 8 N s/m damping (the
  rule of ``paper_manipulations.py``, gamma scaled with d_th^2); the scene's earlier 2e-5
  gave 2.4 N s/m. A sweep (2e-5 to 5e-4) shows what the choice does.
- Each episode is replayed through the controller's own force law (the gallbladder's
  fixture added at its time): raw (unsaturated) force, repulsive and guiding parts,
  checked against the logged master force (``replay_error_n``); the instrument's distance
  to each fixture (vfix's engine) and each organ (MuJoCo ``mj_geomDistance``).

Run ``vfix compare paper_stomach`` (30 episodes, 4-5 min on 2 loaded cores; ``--quick``:
1 seed, 3.5 s task, no marking drive, no sweep, ~10 s). Results in
``comparisons/results/paper_stomach/``: ``results.md``, ``results.csv`` (mean/min/max per
controller and gain), ``episodes.csv``, ``renders.png``, ``trajectory.png``, ``force.png``,
``distance.png``. Markdown in ``paper_stomach_report.py``, figures in
``paper_stomach_plots.py``; the simulation is deterministic for a seed.
"""

from __future__ import annotations

import dataclasses
import logging
import sys
from pathlib import Path

import numpy as np

from vfix.control import make_controller
from vfix.distance import DistanceEngine
from vfix.fixtures import FixtureSet
from vfix.fixtures.coverage import coverage
from vfix.robot import RobotModel
from vfix.scenarios import SCENARIO_DIR, Scenario, load_scenario
from vfix.sim.batch import EpisodeJob, EpisodeOutcome, run_batch
from vfix.sim.force_replay import replay_apf_forces
from vfix.sim.results import EpisodeResult

# The helper modules sit next to this script (``vfix compare`` loads it by path).
sys.path.insert(0, str(Path(__file__).resolve().parent))
import paper_stomach_plots as plots
from _common import rounded, run_as_script, stats, write_csv
from paper_stomach_report import APFS, write_markdown

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "paper_stomach"
SCENARIO_PATH = SCENARIO_DIR / "stomach.toml"
CONTROLLERS = (*APFS, "qp")
SEEDS = tuple(range(5))
SWEEP = (2e-5, 2e-4, 5e-4)  # the other guiding gains run [N m s]
EARLIER_GAIN = 2e-5  # the scene's gain before this experiment [N m s]
PLOT_SEED = 0
STRIDE = 5  # plotted series: one point per 5 cycles (5 ms), peaks and dips kept
PROCESSES = 2
QUICK = {"seeds": (0,), "sweep": (), "duration_s": 3.5}
GOALS = ("lesion", "gallbladder", "lesion", "spleen", "lesion")  # what each hand goal is near
CAMERA = {"lookat": (0.47, -0.005, 0.06), "distance": 0.34, "azimuth": 180, "elevation": -40}


def variant(scenario: Scenario, gain: float, quick: bool) -> Scenario:
    """The scene with apf-guided's guiding gain ``gain`` [N m s], and for ``quick`` the
    first 3.5 s of the task without the marking drive.
    """
    over = {k: dict(v) for k, v in scenario.controller_overrides.items()}
    over.setdefault("apf-guided", {})["guiding_gain"] = gain
    s = dataclasses.replace(scenario, controller_overrides=over)
    if quick:
        sim = dataclasses.replace(s.sim, marking_phase=False)
        s = dataclasses.replace(s, duration_s=QUICK["duration_s"], sim=sim)
    return s


# --- worker side ------------------------------------------------------------------------


def extract(result: EpisodeResult, render: bool = False) -> dict:
    """Replay of one episode: forces (APF), instrument distances, coverage, series."""
    import mujoco  # after vfix.sim, which selects the EGL backend for the renders

    s, log, scene = result.scenario, result.log, result.scene
    robot, n = RobotModel(s.robot), log.t.size
    full = FixtureSet(result.fixtures)
    added = {name: t for t, name in result.fixture_events}
    raw = rep = gui = master = np.zeros((n, 3))  # the QP renders no APF forces
    if result.controller_name in APFS:
        forces = replay_apf_forces(result)
        raw, rep, gui = forces.at_tip_n, forces.repulsive_n, forces.guiding_n
        master = forces.master_n
    engine, r_shaft = DistanceEngine(full), robot.capsule_radii[[robot.shaft_index]]
    shaft, organs = int(scene.capsule_geom_ids[robot.shaft_index]), scene.protected_geom_ids
    inst, clear = np.empty((n, len(full))), np.empty((n, len(organs)))
    for k in range(n):
        robot.update(log.q[k])
        segment = robot.shaft_inside_segment(s.trocar_in_base)[None]
        inst[k] = engine.query(segment, r_shaft).distance[0]
        scene.data.qpos[:] = log.q[k]
        mujoco.mj_kinematics(scene.model, scene.data)
        for j, g in enumerate(organs.tolist()):
            clear[k, j] = mujoco.mj_geomDistance(scene.model, scene.data, shaft, g, 1.0, None)
    for j, name in enumerate(full.names):  # a fixture added mid-run is absent before
        inst[log.t < added.get(name, -1.0), j] = np.inf
    organ_of = {f.name: f.organ for f in s.fixtures}
    raw_n, rep_n, gui_n = (np.linalg.norm(a, axis=1) for a in (raw, rep, gui))
    sl = slice(None, None, STRIDE)
    vfix_logger = logging.getLogger("vfix")
    level = vfix_logger.level
    vfix_logger.setLevel(logging.ERROR)  # coverage() warns below 100 %: results.md has the numbers
    try:
        cover = [coverage(full[f], s.organ(organ_of[f]).shape).fraction_inside for f in full.names]
    finally:
        vfix_logger.setLevel(level)
    out = {
        "fixtures": full.names,
        "organs": scene.protected_names,
        "inst_min": inst.min(axis=0),
        "clear_min": clear.min(axis=0),
        "coverage": cover,
        "raw_peak_n": float(raw_n.max()),
        "saturated_cycles": int(np.sum(raw_n > np.linalg.norm(master, axis=1) + 1e-9)),
        "repulsive_peak_n": float(rep_n.max()),
        "guiding_peak_n": float(gui_n.max()),
        "guiding_impulse_ratio": float(gui_n.sum() / rep_n.sum()) if rep_n.sum() > 0 else 0.0,
        "replay_error_n": (
            float(np.abs(master - log.force).max()) if result.controller_name in APFS else 0.0
        ),
        "goal_closest_mm": goal_closest(s, log.t, log.tip),
        "vertices": [f.vertices.copy() for f in result.fixtures],
        "series": {
            "t": log.t[sl],
            "tip": log.tip[sl],
            "ref": log.tip_reference[sl],
            "inst": _every(np.minimum, inst),
            "clear": _every(np.minimum, clear),
            "arm_clear": _every(np.minimum, log.clearance),
            "raw": _every(np.maximum, raw_n),
            "master": _every(np.maximum, np.linalg.norm(log.force, axis=1)),
            "rep": _every(np.maximum, rep_n),
            "gui": _every(np.maximum, gui_n),
        },
    }
    if render:
        out["renders"] = renders(result, inst[:, full.names.index("vf_gallbladder")])
    return out


def _every(reduce: np.ufunc, a: np.ndarray) -> np.ndarray:
    """``a`` reduced over blocks of STRIDE cycles (np.minimum: the dips kept, np.maximum:
    the peaks), aligned with ``log.t[::STRIDE]``.
    """
    return reduce.reduceat(a, np.arange(0, len(a), STRIDE), axis=0)


def extract_render(result: EpisodeResult) -> dict:
    """:func:`extract` with the MuJoCo renders (one episode of the run)."""
    return extract(result, render=True)


def goal_closest(s: Scenario, t: np.ndarray, tip: np.ndarray) -> list[float]:
    """Per hand goal, the tip's closest approach to it [mm], from the previous goal's time
    to the next one's.
    """
    times = [0.0] + [g.t_s for g in s.operator.goals] + [np.inf]
    out = []
    for i, g in enumerate(s.operator.goals):
        w = (t >= times[i]) & (t <= times[i + 2])
        out.append(float(1e3 * np.linalg.norm(tip[w] - g.position_m, axis=1).min(initial=np.inf)))
    return out


def renders(result: EpisodeResult, d_gallbladder: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """Images of the scene at t = 0 without and with the fixtures (cf. Figs. 15, 16), and
    close up with the instrument nearest the gallbladder's fixture (cf. Fig. 17).
    """
    import mujoco

    scene, log = result.scene, result.log
    k17, images = int(np.argmin(d_gallbladder)), []
    close_up = {**CAMERA, "lookat": tuple(log.tip[k17]), "distance": 0.16, "azimuth": 150}
    for k, shown, view, title in (
        (0, False, CAMERA, "cf. Fig. 15: the scene at t = 0, the lesion in red"),
        (0, True, CAMERA, "cf. Fig. 16: the four marked fixtures (blue)"),
        (
            k17,
            True,
            close_up,
            f"cf. Fig. 17: the instrument at vf_gallbladder, t = {log.t[k17]:.2f} s",
        ),
    ):
        for name in scene.fixture_geom_ids:
            scene.show_fixture(name, shown)
        scene.data.qpos[:] = log.q[k]
        mujoco.mj_forward(scene.model, scene.data)
        cam = mujoco.MjvCamera()
        for key, value in view.items():
            setattr(cam, key, value)
        with mujoco.Renderer(scene.model, height=480, width=640) as renderer:
            renderer.update_scene(scene.data, camera=cam)
            images.append((title, renderer.render().copy()))
    return images


# --- parent side: jobs and numbers ------------------------------------------------------


def make_jobs(scenario: Scenario, config: dict) -> list[EpisodeJob]:
    """Every controller at the scene's guiding gain (case ``main``), then apf-guided at the
    sweep's other gains (cases ``gain<g>``).
    """
    base = variant(scenario, config["gain"], config["quick"])
    jobs = []
    for c in CONTROLLERS:
        for seed in config["seeds"]:
            post = extract_render if (c, seed) == ("apf-guided", PLOT_SEED) else extract
            jobs.append(EpisodeJob(base, c, seed, tag="main", post=post))
    for g in config["sweep"]:
        s = variant(scenario, g, config["quick"])
        jobs += [EpisodeJob(s, "apf-guided", sd, f"gain{g:g}", extract) for sd in config["seeds"]]
    return jobs


def episode_row(o: EpisodeOutcome, apf_tips: dict) -> dict:
    """One row per episode: distances [mm], forces [N], times [s], path [m]."""
    m, x, job = o.metrics, o.extra, o.job
    gain = job.scenario.overrides_for("apf-guided")["guiding_gain"]
    row = {
        "case": job.tag,
        "controller": job.controller,
        "seed": job.seed,
        "guiding_gain": gain if job.controller == "apf-guided" else None,
        "judge_collisions": m["judge_collisions"],
        "arm_clearance_mm": 1e3 * m["min_clearance_m"],
        "arm_fixture_mm": 1e3 * m["min_fixture_distance_m"],
    }
    row.update({f"inst_{k}_mm": 1e3 * v for k, v in zip(x["organs"], x["clear_min"], strict=True)})
    row.update({f"inst_{k}_mm": 1e3 * v for k, v in zip(x["fixtures"], x["inst_min"], strict=True)})
    row.update({f"coverage_{k}": v for k, v in zip(x["fixtures"], x["coverage"], strict=True)})
    row["master_peak_n"] = m["master_force_max_n"]
    for key in ("raw_peak_n", "saturated_cycles", "repulsive_peak_n", "guiding_peak_n"):
        row[key] = x[key]
    row["guiding_impulse_ratio"], row["replay_error_n"] = (
        x["guiding_impulse_ratio"],
        x["replay_error_n"],
    )
    apf = apf_tips.get(job.seed)
    dev = None if apf is None else 1e3 * np.linalg.norm(x["series"]["tip"] - apf, axis=1).max()
    row["dev_from_apf_mm"], row["oscillations"] = dev, m["distance_oscillations"]
    row["time_to_target_s"], row["path_m"] = m["time_to_goal_s"], m["path_length_m"]
    row["jerk_rms"] = m["jerk_rms"]
    row.update({f"goal{i}_closest_mm": v for i, v in enumerate(x["goal_closest_mm"])})
    row["step_cpu_p99_us"], row["step_p99_us"] = m["step_cpu_us"]["p99"], m["step_time_us"]["p99"]
    row["marking_s"], row["marking_contacts"] = m["marking_duration_s"], m["marking_contacts"]
    return {k: (rounded(v, 6) if isinstance(v, float) else v) for k, v in row.items()}


def summarise(episodes: list[dict]) -> list[dict]:
    """One row per (case, controller): mean, min and max over the seeds of every numeric
    column, and the sum of judge collisions.
    """
    groups: dict[tuple, list[dict]] = {}
    for e in episodes:
        groups.setdefault((e["case"], e["controller"]), []).append(e)
    rows = []
    for (case, controller), group in groups.items():
        row = {"case": case, "controller": controller, "n_seeds": len(group)}
        row["guiding_gain"] = group[0]["guiding_gain"]
        row["judge_collisions_sum"] = sum(e["judge_collisions"] for e in group)
        for key in list(group[0])[4:]:
            mean, lo, hi = stats(e[key] for e in group)
            row.update({f"{key}_mean": rounded(mean), f"{key}_min": lo, f"{key}_max": hi})
        rows.append(row)
    return rows


# --- main -------------------------------------------------------------------------------


def main(out_dir: Path | None = None, quick: bool = False, seeds: int | None = None) -> dict:
    """Run the stomach scene with apf, apf-guided and qp over seeds, and apf-guided over
    the guiding gains; write results.md, results.csv, episodes.csv and the figures.

    Args:
        out_dir: Output folder (default ``comparisons/results/paper_stomach``).
        quick: 1 seed, the first 3.5 s of the task, no marking drive, no sweep.
        seeds: Number of seeds (0..seeds-1) instead of 5.

    Returns:
        ``{"rows", "episodes", "paths": {name: Path}, "config"}``.
    """
    out = Path(out_dir) if out_dir is not None else DEFAULT_OUT
    out.mkdir(parents=True, exist_ok=True)
    scenario = load_scenario(SCENARIO_PATH)
    gain = scenario.overrides_for("apf-guided")["guiding_gain"]
    config = {"seeds": SEEDS, "sweep": SWEEP, "quick": quick, "gain": gain, "goals": GOALS}
    if quick:
        config.update(seeds=QUICK["seeds"], sweep=QUICK["sweep"])
    if seeds is not None:
        config["seeds"] = tuple(range(seeds))
    config["earlier_gain"] = EARLIER_GAIN
    jobs = make_jobs(scenario, config)
    outcomes = run_batch(jobs, processes=PROCESSES, desc="paper stomach")
    main_runs = {(o.job.controller, o.job.seed): o.extra for o in outcomes if o.job.tag == "main"}
    apf_tips = {sd: x["series"]["tip"] for (c, sd), x in main_runs.items() if c == "apf"}
    episodes = [episode_row(o, apf_tips) for o in outcomes]
    rows = summarise(episodes)
    paths = {name: out / name for name in ("results.md", "results.csv", "episodes.csv")}
    write_csv(paths["results.csv"], rows, tuple(rows[0]))
    write_csv(paths["episodes.csv"], episodes, tuple(episodes[0]))
    x0, s0 = outcomes[0].extra, jobs[0].scenario
    write_markdown(paths["results.md"], rows, episodes, config, s0, x0["fixtures"], x0["organs"])
    seed0 = {c: main_runs[(c, PLOT_SEED)] for c in CONTROLLERS}
    images, what = seed0["apf-guided"]["renders"], f"apf-guided, seed {PLOT_SEED}"
    paths["renders.png"] = plots.plot_renders(out / "renders.png", images, what)
    paths["trajectory.png"] = plots.plot_trajectory(out / "trajectory.png", seed0, s0, PLOT_SEED)
    over = {"threshold_m": s0.threshold_m, **s0.overrides_for("apf")}
    apf = make_controller("apf", RobotModel(s0.robot), FixtureSet(), s0.trocar_in_base, **over)
    saturation = apf.params.max_force_n  # the master's range in this scene [N]
    paths["force.png"] = plots.plot_force(out / "force.png", main_runs, s0, PLOT_SEED, saturation)
    paths["distance.png"] = plots.plot_distance(out / "distance.png", seed0, s0, PLOT_SEED)
    return {"rows": rows, "episodes": episodes, "paths": paths, "config": config}


if __name__ == "__main__":
    run_as_script(main, __doc__, DEFAULT_OUT, "1 seed, 3.5 s, no sweep", seeds=len(SEEDS))
