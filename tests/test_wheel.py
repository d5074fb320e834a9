"""A wheel that works outside the repository: built from this checkout, installed into a
fresh virtual environment in a temporary folder (reusing this environment's pinned
dependencies), and run from there: its robot and scenarios come from the wheel."""

from __future__ import annotations

import json
import site
import subprocess
import sys
import venv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def fresh(tmp_path_factory) -> Path:
    """The ``bin`` folder of a fresh environment with the wheel installed."""
    root = tmp_path_factory.mktemp("wheel")
    wheels = root / "dist"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(REPO), "--no-deps", "-q", "-w", str(wheels)],
        check=True,
    )
    env_dir = root / "env"
    venv.create(env_dir, with_pip=True)
    python = env_dir / "bin" / "python"
    target = subprocess.run(
        [str(python), "-c", "import site; print(site.getsitepackages()[0])"],
        check=True, capture_output=True, text=True,
    ).stdout.strip()  # fmt: skip
    # The pinned dependencies of this environment, .pth files included (cmeel's), after
    # the fresh environment's own site-packages: vfix itself comes from the wheel.
    ours = site.getsitepackages()[0]
    (Path(target) / "pinned.pth").write_text(f"import site; site.addsitedir({ours!r})\n")
    wheel = next(wheels.glob("vfix-*.whl"))
    subprocess.run([str(python), "-m", "pip", "install", "-q", "--no-deps", str(wheel)], check=True)
    return env_dir / "bin"


def _run(fresh: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(fresh / "vfix"), *args], cwd=cwd, capture_output=True, text=True, timeout=600
    )


def test_the_installed_package_is_the_wheel_and_ships_its_data(fresh, tmp_path) -> None:
    out = subprocess.run(
        [str(fresh / "python"), "-c", "import vfix; print(vfix.__file__)"],
        cwd=tmp_path, check=True, capture_output=True, text=True,
    ).stdout  # fmt: skip
    assert str(fresh.parent) in out and str(REPO) not in out
    listed = _run(fresh, "list", "scenarios", cwd=tmp_path)
    assert listed.returncode == 0, listed.stderr
    paths = listed.stdout.split()
    assert {Path(p).stem for p in paths} == {p.stem for p in (REPO / "scenarios").glob("*.toml")}
    assert all(str(fresh.parent) in p for p in paths)


def test_run_and_demo_work_outside_the_repository(fresh, tmp_path) -> None:
    run = _run(fresh, "run", "paper_box", "--controller", "qp", "--out", "run", cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-2000:]
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["scenario"] == "paper_box" and metrics["judge_collisions"] == 0
    demo = _run(fresh, "demo", "--out", "demo", cwd=tmp_path)
    assert demo.returncode == 0, demo.stderr[-2000:]
    assert (tmp_path / "demo" / "table.md").is_file()
