"""Non-convex organs: the paper's single convex hull vs a convex decomposition (CoACD).

- Scenes: the shipped ``nonconvex_duodenum`` (a C), ``nonconvex_kidney`` (a bean, target
  in its hilum) and ``nonconvex_stomach`` (a J-shaped tube, target in its lesser
  curvature), each organ a closed triangle mesh with the target at its concavity's
  centre; the hand goes above the concavity, then down onto the target.
- Variants, both with the same 2 mm margin and no inflation: ``hull`` (the organ's
  convex hull, the paper's one fixture, from the mesh's vertices) and ``pieces`` (the
  scene's own fixture: the CoACD decomposition at threshold 0.05, a
  :class:`~vfix.fixtures.FixtureGroup`).
- Controller ``qp`` (the whole-arm filter); judged by MuJoCo on the organ as a finer
  decomposition of its own (see :mod:`vfix.sim.scene_spec`).
- Per variant: coverage and over-protection of the organ
  (:func:`vfix.fixtures.protection.protection_report`: forbidden volume outside the organ
  / organ volume), pieces, whether the target is reached, judge collisions, fixture
  penetration, the controller's step time.
- Figures: ``pieces.png``, the pieces (and the hull) over each organ, top view;
  ``trajectories.png``, the tip's path (side view) and its distance to the target over
  time for both variants (seed 0).

Run ``python comparisons/nonconvex_organs.py`` (~2 min on 2 cores) or ``--quick``.
Results go to ``comparisons/results/nonconvex_organs/``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import _common as common
import numpy as np

from vfix.fixtures.protection import protection_report
from vfix.robot import RobotModel
from vfix.scenarios import load_scenario
from vfix.scenarios.schema import FixtureDef
from vfix.sim.batch import EpisodeJob, EpisodeOutcome
from vfix.sim.fixture_build import build_fixture
from vfix.sim.results import EpisodeResult

DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "nonconvex_organs"
SCENES = ("nonconvex_duodenum", "nonconvex_kidney", "nonconvex_stomach")
VARIANTS = ("hull", "pieces")
SEEDS = 3
STRIDE = 10
EPISODE_FIELDS = (
    "scenario", "variant", "seed", *common.JUDGED_FIELDS, "step_time_median_us", "step_time_p99_us",
)  # fmt: skip
FIELDS = (
    "scenario", "variant", "pieces", "faces", "coverage", "over_protection",
    "over_protection_stderr", "episodes", "goals_reached", "judge_collisions",
    "max_penetration_mm", "min_clearance_mm", "final_tip_error_mm_mean",
    "step_time_median_us", "step_time_p99_us",
)  # fmt: skip


def single_hull(scenario):
    """The scenario with its organ's fixture replaced by the hull of the organ's mesh."""
    f = scenario.fixtures[0]
    mesh = scenario.organ(f.organ).shape
    hull = FixtureDef(f.name, "points", organ=f.organ, points_m=mesh.to_base(mesh.vertices),
                      merge_radius_m=1e-4, inflation=1.0, margin_m=f.margin_m)  # fmt: skip
    return dataclasses.replace(scenario, fixtures=(hull,))


def variant(name: str, tag: str):
    base = load_scenario(name)
    return single_hull(base) if tag == "hull" else base


def series(result: EpisodeResult) -> dict:
    """Worker-side extract: the tip's path and its distance to the target."""
    log, goal = result.log, result.scenario.operator.goals[-1].position_m
    tip = log.tip[::STRIDE].copy()
    return {
        "t": log.t[::STRIDE].copy(),
        "tip": tip,
        "to_target": np.linalg.norm(tip - goal, axis=1),
    }


def make_jobs(seeds: tuple[int, ...]) -> list[EpisodeJob]:
    return [
        EpisodeJob(variant(name, tag), "qp", seed, tag=tag, post=series)
        for name in SCENES for tag in VARIANTS for seed in seeds
    ]  # fmt: skip


def protection(name: str, tag: str) -> tuple[dict, tuple]:
    """Coverage / over-protection of the variant's fixture, and its pieces."""
    s = variant(name, tag)
    f = s.fixtures[0]
    built = build_fixture(s, RobotModel(s.robot), f, 0).fixture
    pieces = getattr(built, "pieces", (built,))
    r = protection_report(list(pieces), s.organ(f.organ).shape, n_volume=40000, seed=0)
    faces = int(sum(len(p.triangles) for p in pieces))
    return {
        "pieces": r.n_pieces, "faces": faces, "coverage": round(r.coverage, 4),
        "over_protection": round(r.over_protection, 3),
        "over_protection_stderr": round(r.over_protection_stderr, 3),
    }, pieces  # fmt: skip


def markdown(rows: list[dict], n_seeds: int, wall_s: float) -> str:
    head = (
        "| scene | fixture | pieces (faces) | coverage | over-protection | target reached | "
        "judge collisions | max fixture penetration [mm] | min clearance [mm] | "
        "final tip to target [mm] | step median / p99 [us] |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|"
    )
    lines = [
        f"| {r['scenario']} | {r['variant']} | {r['pieces']} ({r['faces']}) | "
        f"{100 * r['coverage']:.1f} % | {100 * r['over_protection']:.0f} +- "
        f"{100 * r['over_protection_stderr']:.0f} % | {r['goals_reached']}/{r['episodes']} | "
        f"{r['judge_collisions']} | {r['max_penetration_mm']:.2f} | "
        f"{r['min_clearance_mm']:.1f} | {r['final_tip_error_mm_mean']:.1f} | "
        f"{r['step_time_median_us']} / {r['step_time_p99_us']} |"
        for r in rows
    ]
    by = {(r["scenario"], r["variant"]): r for r in rows}
    shares = [by[(n, "pieces")]["over_protection"] / by[(n, "hull")]["over_protection"]
              for n in SCENES]  # fmt: skip
    ratio = ", ".join(
        f"{n.removeprefix('nonconvex_')} {x:.2f}" for n, x in zip(SCENES, shares, strict=True)
    )
    reading = [
        "- Over-protection (volume forbidden outside the organ / the organ's volume): the "
        f"pieces forbid this share of what the hull forbids: {ratio}. What remains is "
        "mostly the 2 mm margin around a thin tube (a 2 mm shell around an 11 mm tube is "
        "already 40 % of its volume).",
        "- The hull fills the concavity: the target lies inside it, and `qp` stops the tip "
        "on the hull's top, "
        + ", ".join(f"{by[(n, 'hull')]['final_tip_error_mm_mean']:.0f}" for n in SCENES)
        + " mm from the target; the pieces leave the concavity free and `qp` reaches the "
        "target in every episode.",
        "- Coverage is of the organ's surface samples inside the forbidden region (both "
        "cover the organ). The judge watches the organ as its own finer decomposition, "
        "never the hull.",
        "- Step times are this machine's with other work running (2 cores shared); the "
        "pieces variant has more fixtures (rows over more pairs) than the hull.",
    ]
    intro = (
        f"Written by `comparisons/nonconvex_organs.py` (its docstring has the design). "
        f"{len(SCENES)} scenes x {len(VARIANTS)} fixtures x {n_seeds} seeds with `qp` "
        f"in {wall_s:.0f} s on 2 processes. Judged by MuJoCo."
    )
    title = "Non-convex organs: one hull vs a convex decomposition"
    return common.results_page(
        title, intro, [head, *lines], reading, ("pieces.png", "trajectories.png")
    )


def plot_pieces(path: Path, pieces: dict) -> Path:
    plt = common.pyplot()
    fig, axes = plt.subplots(1, len(SCENES), figsize=(5.0 * len(SCENES), 4.6), squeeze=False)
    colours = plt.get_cmap("tab10")
    for ax, name in zip(axes[0], SCENES, strict=True):
        s = load_scenario(name)
        mesh = s.organ(s.fixtures[0].organ).shape
        tri = mesh.to_base(mesh.vertices)[mesh.faces][:, :, :2] * 1e3
        for t in tri:
            ax.fill(t[:, 0], t[:, 1], color="0.6", alpha=0.08, lw=0)
        for k, p in enumerate(pieces[(name, "pieces")]):
            o = common.outline(p.vertices[:, :2]) * 1e3
            ax.plot(o[:, 0], o[:, 1], color=colours(k % 10), lw=1.2)
        h = common.outline(pieces[(name, "hull")][0].vertices[:, :2]) * 1e3
        ax.plot(h[:, 0], h[:, 1], "k--", lw=1.2, label="single hull (+2 mm)")
        goal = s.operator.goals[-1].position_m * 1e3
        ax.plot(goal[0], goal[1], "r*", ms=12, label="target")
        ax.set_aspect("equal")
        ax.set_title(f"{name}: {len(pieces[(name, 'pieces')])} pieces (+2 mm), top view")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.legend(loc="lower right", fontsize=8)
    return common.save_figure(fig, path)


def plot_trajectories(path: Path, outcomes: list[EpisodeOutcome]) -> Path:
    plt = common.pyplot()
    fig, axes = plt.subplots(2, len(SCENES), figsize=(5.0 * len(SCENES), 7.5), squeeze=False)
    colours = {"hull": "tab:orange", "pieces": "tab:blue"}
    for col, name in enumerate(SCENES):
        s = load_scenario(name)
        mesh = s.organ(s.fixtures[0].organ).shape
        v = mesh.to_base(mesh.vertices) * 1e3
        near = np.abs(v[:, 1]) < 4.0  # the organ's section in the plane y = 0
        axes[0, col].plot(
            v[near, 0], v[near, 2], ".", color="0.6", ms=3, label="organ (|y| < 4 mm)"
        )
        for o in (o for o in outcomes if o.scenario_name == name and o.job.seed == 0):
            x = o.extra
            axes[0, col].plot(
                x["tip"][:, 0] * 1e3,
                x["tip"][:, 2] * 1e3,
                color=colours[o.job.tag],
                label=o.job.tag,
            )
            axes[1, col].plot(
                x["t"], x["to_target"] * 1e3, color=colours[o.job.tag], label=o.job.tag
            )
        goal = s.operator.goals[-1].position_m * 1e3
        axes[0, col].plot(goal[0], goal[2], "r*", ms=12, label="target")
        axes[0, col].set_xlim(v[:, 0].min() - 10.0, v[:, 0].max() + 10.0)
        axes[0, col].set_aspect("equal")
        axes[0, col].set_title(f"{name}: tip path, side view (seed 0)")
        axes[0, col].set_xlabel("x [mm]")
        axes[0, col].set_ylabel("z [mm]")
        axes[1, col].axhline(
            s.operator.goal_tolerance_m * 1e3, color="k", lw=0.6, ls=":", label="goal tolerance"
        )
        axes[1, col].set_xlabel("t [s]")
        axes[1, col].set_ylabel("tip to target [mm]")
        for ax in axes[:, col]:
            ax.legend(fontsize=8)
    return common.save_figure(fig, path)


def main(out_dir: Path | None = None, quick: bool = False, seeds: int | None = None) -> dict:
    """Measure each variant's protection, run its episodes; write results.md,
    results.csv, episodes.csv, pieces.png and trajectories.png.

    Returns:
        ``{"rows", "episodes", "paths"}``.
    """
    shielding, pieces = {}, {}
    for name in SCENES:
        for tag in VARIANTS:
            shielding[(name, tag)], pieces[(name, tag)] = protection(name, tag)
    out, chosen, outcomes, wall = common.timed_batch(
        make_jobs, out_dir, DEFAULT_OUT, quick, seeds, SEEDS, "non-convex organs"
    )

    def summary(name: str, tag: str, g: list[dict]) -> dict:
        return {
            **shielding[(name, tag)],
            "step_time_median_us": common.median_of(g, "step_time_median_us", 1),
            "step_time_p99_us": common.median_of(g, "step_time_p99_us", 1),
        }

    rows, episodes, paths = common.variant_tables(
        out, outcomes, SCENES, VARIANTS, summary, FIELDS, EPISODE_FIELDS
    )
    paths["md"].write_text(markdown(rows, len(chosen), wall), encoding="utf-8")
    paths["pieces_png"] = plot_pieces(out / "pieces.png", pieces)
    paths["trajectories_png"] = plot_trajectories(out / "trajectories.png", outcomes)
    return {"rows": rows, "episodes": episodes, "paths": paths}


if __name__ == "__main__":
    common.run_as_script(main, __doc__, DEFAULT_OUT, "one seed", seeds=SEEDS)
