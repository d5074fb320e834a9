"""``vfix bench instructions`` without valgrind says what to install."""

import os
import subprocess
import sys
from pathlib import Path


def test_without_valgrind_the_bench_says_what_to_install(tmp_path) -> None:
    # A PATH with this interpreter's directory only: no valgrind on it.
    env = {**os.environ, "PATH": str(Path(sys.executable).parent)}
    out = tmp_path / "i.json"
    command = [sys.executable, "-m", "vfix.cli", "bench", "instructions", "--json", str(out)]
    run = subprocess.run(command, env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode != 0
    assert "valgrind" in run.stderr and "apt-get install valgrind" in run.stderr
    assert not out.exists()
