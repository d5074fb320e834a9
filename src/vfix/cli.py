"""The ``vfix`` command: demo, run, check, list, mark, bench, stress, compare, view."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from pathlib import Path

from vfix.cli_types import image_file, output_folder, tcp_port
from vfix.errors import VfixError

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_OUT = Path("out")
DEFAULT_MARK_OUT = DEFAULT_OUT / "fixture_generation.png"
#: The experiment scripts of ``comparisons/``, in the order ``vfix compare all`` runs them.
COMPARISONS = (
    "fixture_generation",
    "distance_backends",
    "paper_manipulations",
    "paper_stomach",
    "controllers",
    "moving_organs",
    "nonconvex_organs",
)


def _cmd_mark(args: argparse.Namespace) -> int:
    """Simulated marking on a box organ, then the fixture picture; with ``--mesh``, an
    organ mesh's convex decomposition against its single hull.
    """
    from vfix.fixtures.picture import box_organ_marking_picture

    if args.mesh is not None:
        from vfix.fixtures.mesh_picture import mesh_decomposition_picture

        out = args.out if args.out != DEFAULT_MARK_OUT else DEFAULT_OUT / "mesh_pieces.png"
        print(mesh_decomposition_picture(out, args.mesh, threshold=args.threshold,
                                         max_pieces=args.max_pieces, margin_m=args.margin,
                                         scale=args.scale, seed=args.seed))  # fmt: skip
        return 0

    print(
        box_organ_marking_picture(
            args.out,
            n_points=args.points,
            noise_m=args.noise,
            merge_radius_m=args.merge_radius,
            inflation=args.inflation,
            seed=args.seed,
        )
    )
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.what == "distance":
        from vfix.bench.distance_bench import run_distance_bench as run
    elif args.what == "episode":
        from vfix.bench.episode_bench import run_episode_bench as run
    elif args.what == "instructions":
        from vfix.bench.instruction_bench import run_instruction_bench as run
    else:
        from vfix.bench.controller_bench import run_controller_bench as run
    options = {"profile": True} if args.profile else {}
    if args.profile and args.what != "controller":
        raise VfixError("--profile is an option of `vfix bench controller` only")
    result = run(args.json, quick=args.quick, **options)
    if args.json is None:
        print(json.dumps(result, indent=2))
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    if args.what == "controllers":
        from vfix.control.registry import CONTROLLER_NAMES

        print("\n".join(CONTROLLER_NAMES))
    else:
        from vfix.scenarios import shipped_scenarios

        print("\n".join(str(p) for p in shipped_scenarios()))
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from vfix.sim.outputs import run_and_write

    metrics = run_and_write(args.scenario, args.controller, args.out, seed=args.seed)
    print(json.dumps(metrics, indent=2))
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from vfix.sim.demo import run_demo

    return run_demo(args.out)


def _cmd_check(args: argparse.Namespace) -> int:
    from vfix.sim.regression import check_scenarios

    return check_scenarios(
        args.scenarios, args.golden, controller=args.controller, update=args.update
    )


def load_comparison(name: str):
    """The module of ``comparisons/<name>.py`` (a source checkout's experiment script).

    Registered in ``sys.modules`` under ``name``, with ``comparisons/`` on ``sys.path``:
    its dataclasses and the functions its worker processes run are looked up by name
    (a spawned worker imports the script again from there).

    Raises:
        VfixError: No such script (``vfix compare`` needs the repository's comparisons/).
    """
    import importlib.util

    path = REPO_ROOT / "comparisons" / f"{name}.py"
    if not path.is_file():
        raise VfixError(
            f"{path} not found: `vfix compare` runs the experiment scripts of a source "
            f"checkout (comparisons/); known experiments: {', '.join(COMPARISONS)}"
        )
    if name in sys.modules and getattr(sys.modules[name], "__file__", None) == str(path):
        return sys.modules[name]
    if str(path.parent) not in sys.path:
        sys.path.insert(0, str(path.parent))
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _cmd_compare(args: argparse.Namespace) -> int:
    import inspect
    import time

    from vfix.sim.batch import batches_on
    from vfix.task_pool import TaskPool

    names = COMPARISONS if args.name == "all" else (args.name,)
    total = time.perf_counter()
    # Without --workers or --ray each experiment runs on its own 2 processes.
    local = args.ray is None and args.workers is None
    pool = None if local else TaskPool(args.workers or 2, ray=args.ray)
    for name in names:
        module = load_comparison(name)
        out = None if args.out is None else (args.out / name if args.name == "all" else args.out)
        kwargs = {"quick": args.quick}
        if args.seeds is not None:
            if "seeds" in inspect.signature(module.main).parameters:
                kwargs["seeds"] = args.seeds
            else:
                print(f"vfix compare: {name} has no seeds option; --seeds ignored there")
        start = time.perf_counter()
        with batches_on(pool):
            result = module.main(out, **kwargs)
        where = Path(next(iter(result["paths"].values()))).parent
        print(f"{name}: {time.perf_counter() - start:.1f} s, wrote {where}", flush=True)
    if pool is not None:
        pool.close()
    if len(names) > 1:
        print(f"all: {time.perf_counter() - total:.1f} s")
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    import faulthandler
    import signal
    import time

    from vfix.viewer import open_viewer

    viewer = open_viewer(
        args.target, controller=args.controller, seed=args.seed, host=args.host, port=args.port
    )
    if hasattr(signal, "SIGUSR1"):  # a server that seems stuck: kill -USR1 PID prints stacks
        faulthandler.register(signal.SIGUSR1, all_threads=True)
    with viewer:
        try:  # from the first line on: Ctrl-C may come as soon as the address is out
            print(f"vfix view: open {viewer.url} (Ctrl-C to stop)", flush=True)
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            print("vfix view: stopping")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``vfix`` argument parser: one sub-command each (demo, run, check, list, mark,
    bench, stress, compare, view), each bound to its handler as ``func``.
    """
    parser = argparse.ArgumentParser(prog="vfix", description=__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("demo", help="the paper's box scene with APF, APF+guiding and the QP filter")
    # A str default goes through `type` too: an unusable default stops here, not after.
    p.add_argument("--out", type=output_folder, default=str(DEFAULT_OUT / "demo"))
    p.set_defaults(func=_cmd_demo, on_interrupt=_out_kept)

    p = sub.add_parser("run", help="run one scenario with one controller")
    p.add_argument("scenario", type=Path)
    p.add_argument("--controller", default="qp")
    p.add_argument("--out", type=output_folder, default=str(DEFAULT_OUT / "run"))
    p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    p.set_defaults(func=_cmd_run, on_interrupt=_out_kept)

    p = sub.add_parser("check", help="run scenarios and compare metrics with golden values")
    p.add_argument("scenarios", type=Path, nargs="+")
    p.add_argument("--golden", type=Path, required=True)
    p.add_argument("--controller", default="qp")
    p.add_argument("--update", action="store_true", help="rewrite the golden file")
    p.set_defaults(func=_cmd_check, on_interrupt=lambda a: f"{a.golden} is unchanged")

    p = sub.add_parser("list", help="shipped scenarios or controller names, one per line")
    p.add_argument("what", choices=["scenarios", "controllers"])
    p.set_defaults(func=_cmd_list)

    p = sub.add_parser("mark", help="simulated marking of a box organ and the fixture picture")
    p.add_argument("--out", type=image_file, default=str(DEFAULT_MARK_OUT))
    p.add_argument("--points", type=int, default=60)
    p.add_argument("--noise", type=float, default=0.0005, help="marking noise [m]")
    p.add_argument("--merge-radius", type=float, default=0.008, help="[m]")
    p.add_argument("--inflation", type=float, default=1.15)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--mesh",
        type=Path,
        default=None,
        help="an organ mesh (STL/OBJ/PLY/OFF): its convex decomposition vs one hull",
    )
    p.add_argument("--threshold", type=float, default=0.05, help="CoACD concavity (--mesh)")
    p.add_argument("--max-pieces", type=int, default=32, help="most pieces (--mesh)")
    p.add_argument("--margin", type=float, default=0.002, help="clearance [m] (--mesh)")
    p.add_argument("--scale", type=float, default=1.0, help="file units to m (--mesh)")
    p.set_defaults(func=_cmd_mark)

    p = sub.add_parser("bench", help="benchmarks: medians and p99 with the peers in one run")
    p.add_argument("what", choices=["distance", "controller", "episode", "instructions"])
    p.add_argument("--json", default=None, help="write the results to this JSON file")
    p.add_argument("--quick", action="store_true", help="a short smoke run")
    p.add_argument("--profile", action="store_true", help="controller: the QP step part by part")
    p.set_defaults(func=_cmd_bench)

    from vfix.stress.command import add_stress_parser  # the stress campaign's own module
    from vfix.task_pool import add_pool_options

    add_stress_parser(sub)

    p = sub.add_parser("compare", help="run an experiment of comparisons/ (or all of them)")
    p.add_argument("name", choices=[*COMPARISONS, "all"])
    p.add_argument(
        "--out", type=output_folder, default=None,
        help="output folder (with `all`: one sub-folder per experiment); "
        "default: comparisons/results/<name>/",
    )  # fmt: skip
    p.add_argument("--quick", action="store_true", help="the tests' tiny version (seconds)")
    p.add_argument(
        "--seeds", type=int, default=None,
        help="number of seeds for the episode experiments (default 10)",
    )  # fmt: skip
    add_pool_options(
        p, workers_default=None, workers_help="processes (default 2; with --ray: its CPUs)"
    )
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser(
        "view", help="browser viewer: drive a scenario live, or replay a `vfix run` directory"
    )
    p.add_argument("target", type=Path, help="a scenario file (live) or a run directory (replay)")
    p.add_argument("--controller", default="qp", help="live: the first controller")
    p.add_argument("--seed", type=int, default=None, help="live: override the scenario's seed")
    p.add_argument("--host", default="127.0.0.1", help="interface to listen on")
    p.add_argument("--port", type=tcp_port, default=8080, help="taken: the next free one; 0: any")
    p.set_defaults(func=_cmd_view, on_interrupt=lambda a: "nothing was written")
    return parser


def _out_kept(args: argparse.Namespace) -> str:
    """What an interrupted ``vfix run`` / ``demo`` keeps (:func:`vfix.sim.outputs.output_set`)."""
    return f"{args.out} keeps its previous files (they are replaced only once all are written)"


def allow_ctrl_c() -> None:
    """Let Ctrl-C (SIGINT) raise KeyboardInterrupt even when vfix was started with SIGINT
    ignored: a job that a non-interactive shell puts in the background inherits that,
    Python leaves it ignored, and ``vfix view`` or a ``vfix stress`` campaign never
    stopped (the viewer's test hung so under a backgrounded make). Also deliver again a
    Ctrl-C that Python dropped (:func:`_redeliver_dropped_ctrl_c`).
    """
    if threading.current_thread() is threading.main_thread():  # else signal() refuses
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if not getattr(sys.unraisablehook, "redelivers_ctrl_c", False):
        sys.unraisablehook = _redeliver_dropped_ctrl_c(sys.unraisablehook)


def _redeliver_dropped_ctrl_c(previous):
    """A ``sys.unraisablehook``: a KeyboardInterrupt raised in a finalizer or a weakref
    callback is printed and dropped by Python ("Exception ignored in ..."), and the
    command ran on to exit code 0 (seen during ``vfix run``'s setup); raise it again in
    the main thread. From a thread 10 ms later: raised from the hook itself, it would
    land in the hook and be dropped again. Other exceptions go to ``previous``.
    """
    import _thread
    import contextlib

    def hook(unraisable) -> None:
        if unraisable.exc_type is None or not issubclass(unraisable.exc_type, KeyboardInterrupt):
            previous(unraisable)
            return
        with contextlib.suppress(RuntimeError):  # shutting down: nothing left to interrupt
            threading.Timer(0.01, _thread.interrupt_main).start()

    hook.redelivers_ctrl_c = True
    return hook


class Terminated(KeyboardInterrupt):
    """SIGTERM (timeout, SLURM, docker stop) raised as Ctrl-C is: the cleanups run."""


def _terminate(signum, frame) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a second SIGTERM kills a slow cleanup
    raise Terminated


def interrupted(args: argparse.Namespace | None, stop: BaseException | None = None) -> int:
    """Report Ctrl-C (or SIGTERM: ``stop`` a :class:`Terminated`) as one line on stderr,
    with what the command keeps (its parser's ``on_interrupt(args)``, if it sets one;
    ``args`` None: still parsing), and return the shell's code for it, 130 (SIGTERM: 143).
    """
    term = isinstance(stop, Terminated)
    how, code = ("stopped by SIGTERM", 143) if term else ("interrupted", 130)
    if args is None:
        print(f"vfix: {how}; nothing was written", file=sys.stderr)
        return code
    kept = getattr(args, "on_interrupt", None)
    what = kept(args) if kept else "what it had not finished writing may be incomplete"
    print(f"vfix {args.command}: {how}; {what}", file=sys.stderr)
    return code


def main(argv: list[str] | None = None) -> int:
    """Run the ``vfix`` command line on ``argv`` (default: ``sys.argv[1:]``).

    Returns:
        The sub-command's exit code (0 on success), or 2 after printing a
        :class:`~vfix.errors.VfixError`, or an OSError of writing its outputs (disk
        full, no permission), to stderr as one line, or 130 after Ctrl-C (one line:
        :func:`interrupted`), or 143 after SIGTERM (the same line).
    """
    allow_ctrl_c()
    on_main = threading.current_thread() is threading.main_thread()  # else signal() refuses
    previous = signal.signal(signal.SIGTERM, _terminate) if on_main else None
    try:
        return _main(argv)
    finally:  # main() called in a process that goes on (tests): its handler comes back
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _main(argv: list[str] | None) -> int:
    try:  # building the parser imports much of vfix: a Ctrl-C can come that early
        args = build_parser().parse_args(argv)
    except KeyboardInterrupt as e:
        return interrupted(None, e)
    except VfixError as e:  # as early: a MuJoCo that cannot load its MUJOCO_GL backend
        print(f"vfix: error: {e}", file=sys.stderr)
        return 2
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt as e:
        return interrupted(args, e)
    except VfixError as e:
        print(f"vfix {args.command}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # the paths were checked when read; the disk can still refuse
        what = f"{e.filename}: {e.strerror}" if e.filename and e.strerror else str(e)
        print(
            f"vfix {args.command}: error: {what} (check the output path, its permissions "
            "and the free disk space)",
            file=sys.stderr,
        )
        return 2


if __name__ == "__main__":
    sys.exit(main())
