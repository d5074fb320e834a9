"""``vfix stress``: the argument parser and the command (registered by :mod:`vfix.cli`).

Run a campaign (resumable: rerun the same command after an interruption)::

    vfix stress --episodes 1000 --seed 0 --json comparisons/results/stress/stress.json

Replay one episode of it (the seed is in ``failing_seeds`` or the ``.jsonl``)::

    vfix stress --replay 3587916967 --controller qp --out out/stress_3587916967

which writes ``scenario.toml`` there and runs it like ``vfix run``; afterwards
``vfix run out/stress_3587916967/scenario.toml --controller qp`` runs it again. Try a fix
on a whole campaign with ``--set NAME.FIELD=VALUE`` (a controller override for every
episode, e.g. ``--set qp.max_joint_accel_rad_s2=20``; give it to ``--replay`` too).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vfix.cli_types import output_file, output_folder
from vfix.stress.campaign import DEFAULT_CONTROLLERS, DEFAULT_DURATION_S, SEED_LIMIT
from vfix.task_pool import add_pool_options, int_at_least

_COLUMNS = (
    ("episodes", "episodes"),
    ("invalid_starts", "invalid starts"),
    ("errors", "errors"),
    ("judge_collisions", "collisions"),
    ("fixture_penetrations", "penetrations>0.5mm"),
    ("max_penetration_m", "max depth [mm]"),
    ("rcm_violations", "RCM>1mm"),
    ("infeasible_cycles", "infeasible cycles"),
    ("overruns", "overruns>1ms"),
)


def _duration(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not 0.1 <= value <= 60.0:
        raise argparse.ArgumentTypeError(f"must be within [0.1, 60] s, got {text}")
    return value


def _seed(text: str) -> int:
    """A campaign or episode seed: in [0, 2**32). Episode seeds are uint32 (a larger one
    went into scenario.toml beyond TOML's integers), and a campaign seed ``a + b * 2**32``
    repeated the scenes of campaign ``a`` (:func:`vfix.stress.campaign.episode_seed`).
    """
    value = int_at_least(0)(text)
    if value >= SEED_LIMIT:
        raise argparse.ArgumentTypeError(f"must be below 2**32 = {SEED_LIMIT}, got {value}")
    return value


def _controllers(text: str) -> tuple[str, ...]:
    from vfix.control.registry import CONTROLLER_NAMES

    names = tuple(n.strip() for n in text.split(",") if n.strip())
    unknown = [n for n in names if n not in CONTROLLER_NAMES]
    if not names or unknown:
        raise argparse.ArgumentTypeError(
            f"unknown controller {unknown[0] if unknown else text!r}; choose among "
            f"{','.join(CONTROLLER_NAMES)}"
        )
    return names


def _override(text: str) -> tuple[str, str, object]:
    """``NAME.FIELD=VALUE`` -> (controller, field, value); VALUE is read as a TOML value
    (``20``, ``true``, ``"daqp"``), else taken as a string.
    """
    import tomllib

    from vfix.control.registry import CONTROLLER_NAMES

    key, sep, raw = text.partition("=")
    name, dot, field = key.strip().partition(".")
    if not (sep and dot and field and name in CONTROLLER_NAMES):
        raise argparse.ArgumentTypeError(
            f"expected NAME.FIELD=VALUE with NAME one of {','.join(CONTROLLER_NAMES)}, got {text!r}"
        )
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return name, field.strip(), value


def add_stress_parser(sub: argparse._SubParsersAction) -> None:
    """Add the ``stress`` subcommand to ``vfix``'s subparsers."""
    p = sub.add_parser(
        "stress",
        help="randomized adversarial campaign (resumable), or --replay one of its episodes",
        description=(
            "Random scenes, adversarial operator, every controller judged by MuJoCo. "
            "Interrupted? Run the same command again: finished episodes are kept in "
            "FILE.jsonl. --replay SEED writes one episode's scenario.toml and runs it."
        ),
    )
    p.add_argument("--episodes", type=int_at_least(1), default=1000)
    p.add_argument("--seed", type=_seed, default=0, help="campaign seed, in [0, 2**32)")
    p.add_argument("--json", type=output_file, help="summary file (episodes go to FILE.jsonl)")
    p.add_argument(
        "--controllers",
        type=_controllers,
        default=DEFAULT_CONTROLLERS,
        help=f"comma-separated names (default {','.join(DEFAULT_CONTROLLERS)})",
    )
    add_pool_options(p, workers_default=2, workers_help="processes (with --ray: its CPUs)")
    p.add_argument(
        "--moving-fraction", type=float, default=0.0, metavar="F",
        help="share of the scenes in which one marked organ breathes or pulses (default 0)",
    )  # fmt: skip
    p.add_argument("--duration", type=_duration, default=DEFAULT_DURATION_S, help="task time [s]")
    p.add_argument(
        "--set",
        type=_override,
        action="append",
        default=[],
        metavar="NAME.FIELD=VALUE",
        help="controller override for every episode, e.g. qp.max_joint_accel_rad_s2=20",
    )
    p.add_argument("--replay", type=_seed, metavar="SEED", help="an episode seed")
    p.add_argument("--controller", help="controller of --replay (default qp)")
    p.add_argument("--out", type=output_folder, default=None, help="output folder of --replay")
    p.set_defaults(func=run_stress_command, on_interrupt=_kept_on_interrupt)


def _replay_out(args: argparse.Namespace) -> Path:
    return args.out or Path("out") / f"stress_{args.replay}"


def _kept_on_interrupt(args: argparse.Namespace) -> str:
    """What an interrupted ``vfix stress`` keeps (``vfix.cli.main`` prints it)."""
    if args.replay is not None:
        return f"{_replay_out(args)} keeps the previous run's metrics, time series and plots"
    if args.json is not None:
        return (
            f"the finished episodes are kept in {args.json}.jsonl: run the same command "
            "again to resume"
        )
    return "nothing was written"


def _table(summary: dict) -> str:
    rows = [" | ".join(["controller", *(title for _, title in _COLUMNS)])]
    for name, c in summary["controllers"].items():
        cells = [name]
        for key, _ in _COLUMNS:
            value = c[key]
            if key == "max_penetration_m":
                cells.append(f"{value * 1e3:.2f}")
            elif key == "infeasible_cycles":
                cells.append(str(value["total"]))
            else:
                cells.append(str(value))
        rows.append(" | ".join(cells))
    return "\n".join(rows)


def run_stress_command(args: argparse.Namespace) -> int:
    """The command: a campaign, or a replay."""
    from vfix.stress.campaign import replay, run_campaign

    overrides: dict[str, dict[str, object]] = {}
    for name, field, value in args.set:
        overrides.setdefault(name, {})[field] = value
    if args.replay is not None:
        controller = args.controller or "qp"
        out = _replay_out(args)
        metrics = replay(
            args.replay, controller, out, duration_s=args.duration, overrides=overrides,
            moving_fraction=args.moving_fraction,
        )  # fmt: skip
        print(json.dumps(metrics, indent=2))
        # stderr: stdout is the metrics' JSON alone, as `vfix run` prints it
        print(f"wrote {out}; run it again: vfix run {out / 'scenario.toml'} --controller "
              f"{controller}", file=sys.stderr)  # fmt: skip
        return 0
    if args.controller is not None or args.out is not None:
        print(
            "vfix stress: error: --controller and --out go with --replay SEED; a campaign "
            "takes --controllers NAME,NAME and --json FILE",
            file=sys.stderr,
        )
        return 2
    if args.json is None:
        print("vfix stress: error: give --json FILE (or --replay SEED)", file=sys.stderr)
        return 2
    # Ctrl-C: vfix.cli.main says so (what is kept: _kept_on_interrupt), exit code 130.
    summary = run_campaign(
        args.episodes, args.seed, args.json, controllers=args.controllers,
        workers=args.workers, duration_s=args.duration, overrides=overrides, ray=args.ray,
        moving_fraction=args.moving_fraction,
    )  # fmt: skip
    print(_table(summary))
    print(f"wrote {args.json} ({summary['timing']['wall_time_s_this_run']} s this run)")
    return 0
