"""Instructions per QP step, counted by valgrind's callgrind: ``vfix bench instructions``.

Wall time on a shared host moves by up to 2x within a minute; the number of instructions
a step executes does not (it moves only with the code and its dependencies' versions),
so it compares two builds across runs. Each case runs the controller bench's closed loop
(:mod:`vfix.bench.closed_loop`) in a child process under ``valgrind --tool=callgrind
--instr-atstart=no``: after :data:`WARM_STEPS` steps (JIT compilation, caches) the child
says so, the parent switches the instrumentation on (``callgrind_control -i on``), the
child runs the counted steps (it waits on its stdin, counting nothing, while the parent
switches), and the parent reads the count from callgrind's dump. The
``loop`` case runs the same loop with a zero command and no controller: its count per
cycle (the path, the loop's own kinematics update) is subtracted from the others'.

Needs valgrind (Debian's ``valgrind`` package); ~30 s a case.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from vfix.errors import BackendNotInstalledError, VfixError

#: The controller bench's cases counted here (``loop``: no controller, subtracted).
CASES = ("qp", "qp_pieces_broad_phase")
WARM_STEPS = 300
_WAIT_S = 600.0


def run_instruction_bench(json_path: str | None, *, quick: bool = False) -> dict:
    """Instructions per step of every case of :data:`CASES`, less the loop's own.

    Returns:
        ``{case}_step_instructions`` per case, ``loop_instructions`` (per cycle, already
        subtracted), ``steps`` and ``valgrind`` (its version).

    Raises:
        BackendNotInstalledError: valgrind or callgrind_control is not on the PATH.
        VfixError: A child failed or did not answer (its output is in the message).
    """
    tools = {name: shutil.which(name) for name in ("valgrind", "callgrind_control")}
    missing = [name for name, path in tools.items() if path is None]
    if missing:
        raise BackendNotInstalledError(
            f"{' and '.join(missing)} not found: install valgrind (Debian: apt-get install "
            "valgrind) to count instructions; `vfix bench controller` times the step instead"
        )
    steps = 50 if quick else 300
    loop = _count(tools, "loop", steps) / steps
    result: dict = {"steps": steps, "loop_instructions": round(loop)}
    for case in CASES:
        result[f"{case}_step_instructions"] = round(_count(tools, case, steps) / steps - loop)
    version = subprocess.run([tools["valgrind"], "--version"], capture_output=True, text=True)
    result["valgrind"] = version.stdout.strip()
    print(f"instructions per step ({steps} steps, the loop's {result['loop_instructions']} a "
          "cycle subtracted):")  # fmt: skip
    for case in CASES:
        print(f"  {case:<24} {result[f'{case}_step_instructions']:>9,}")
    if json_path is not None:
        Path(json_path).write_text(json.dumps(result, indent=2))
    return result


def _count(tools: dict[str, str], case: str, steps: int) -> int:
    """Instructions of ``steps`` cycles of ``case`` in a child under callgrind."""
    with tempfile.TemporaryDirectory(prefix="vfix-callgrind-") as tmp:
        ready, done = Path(tmp, "ready"), Path(tmp, "done")
        child = subprocess.Popen(
            [tools["valgrind"], "--tool=callgrind", "--instr-atstart=no",
             f"--callgrind-out-file={tmp}/callgrind.out", sys.executable, "-m", __name__,
             case, str(steps), tmp],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        try:  # the child blocks on its stdin (no instruction counted) while we switch
            _wait_for(ready, child)
            _control(tools, "-i", "on", child.pid)
            child.stdin.write("go\n")
            child.stdin.flush()
            _wait_for(done, child)
            _control(tools, "-i", "off", child.pid)
            _control(tools, "-d", "", child.pid)
            output, _ = child.communicate("exit\n", timeout=_WAIT_S)
        finally:
            if child.poll() is None:
                child.kill()
        if child.returncode != 0:
            raise VfixError(f"callgrind child for {case!r} failed:\n{output[-2000:]}")
        totals = [
            int(line.split()[1])
            for dump in Path(tmp).glob("callgrind.out*")
            for line in dump.read_text().splitlines()
            if line.startswith("totals:")  # one a dump part
        ]
        return sum(totals)


def _control(tools: dict[str, str], flag: str, value: str, pid: int) -> None:
    subprocess.run(
        [tools["callgrind_control"], flag, *([value] if value else []), str(pid)],
        check=True, capture_output=True,
    )  # fmt: skip


def _wait_for(path: Path, child: subprocess.Popen) -> None:
    deadline = time.monotonic() + _WAIT_S
    while not path.exists():
        if child.poll() is not None or time.monotonic() > deadline:
            output = child.communicate()[0] if child.poll() is not None else ""
            raise VfixError(f"callgrind child did not reach {path.name}:\n{output[-2000:]}")
        time.sleep(0.05)


def _child(case: str, steps: int, tmp: str) -> None:
    """The counted loop (run by the parent under valgrind)."""
    import numpy as np

    from vfix.bench.closed_loop import ClosedLoop, Judge
    from vfix.bench.controller_bench import PIECES_BROAD_PHASE_M, bench_fixtures
    from vfix.bench.piece_fixtures import bench_pieces
    from vfix.control.registry import make_controller
    from vfix.robot import RobotModel, panda_lap_description

    robot = RobotModel(panda_lap_description())
    pieces = case == "qp_pieces_broad_phase"
    fixtures = bench_pieces(bench_fixtures()) if pieces else bench_fixtures()
    overrides = {"broad_phase_m": PIECES_BROAD_PHASE_M} if pieces else {}
    judge = Judge(robot, fixtures)
    if case == "loop":
        zero = np.zeros(robot.nq)
        loop = ClosedLoop(case, robot, lambda q, v: zero, lambda: None, judge)
    else:  # the controller's step alone (the wall-time bench also counts statuses)
        qp = make_controller("qp", robot, fixtures, robot.description.trocar_in_base, **overrides)
        step = lambda q, v: qp.step(q, v, 1e-3).qdot  # noqa: E731
        loop = ClosedLoop(case, robot, step, lambda: qp.reset(robot.home_q), judge)
    loop.run(WARM_STEPS)
    Path(tmp, "ready").touch()
    sys.stdin.readline()  # "go": counting from here
    loop.run(steps)
    Path(tmp, "done").touch()
    sys.stdin.readline()  # "exit", once the counting is off


if __name__ == "__main__":
    _child(sys.argv[1], int(sys.argv[2]), sys.argv[3])
