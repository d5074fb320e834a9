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
