"""The package's public surface: every name in __all__ exists, errors share one base."""

from __future__ import annotations

import inspect

import vfix


def test_all_names_exist_and_are_sorted() -> None:
    missing = [name for name in vfix.__all__ if not hasattr(vfix, name)]
    assert missing == []
    assert vfix.__all__ == sorted(vfix.__all__, key=lambda n: (not n.isupper(), n))


def test_every_error_is_a_vfix_error() -> None:
    errors = [obj for _, obj in inspect.getmembers(vfix.errors, inspect.isclass)]
    raised = [e for e in errors if e.__module__ == "vfix.errors"]
    assert len(raised) >= 10
    assert all(issubclass(e, vfix.VfixError) for e in raised)


def test_the_readme_example_runs() -> None:
    import re
    from pathlib import Path

    readme = (Path(__file__).parents[1] / "README.md").read_text()
    example = re.search(r"```python\n(.*?)```", readme, re.S)
    assert example, "README.md has no python example"
    exec(compile(example.group(1), "README.md", "exec"), {})


def test_import_vfix_is_light() -> None:
    """Fixtures, distances and the robot model load without MuJoCo, placo or matplotlib
    (in a fresh interpreter: this one has imported them already)."""
    import subprocess
    import sys

    code = (
        "import sys, vfix\n"
        "vfix.Fixture, vfix.FixtureSet, vfix.DistanceEngine, vfix.RobotModel\n"
        "print(sorted(m for m in ('mujoco', 'placo', 'matplotlib') if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    assert "run_episode" in dir(vfix) and vfix.run_episode.__module__ == "vfix.sim.episode"


def test_every_lazy_name_is_public() -> None:
    assert set(vfix._LAZY) <= set(vfix.__all__)
