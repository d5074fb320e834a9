"""numba's cache of the kernels is rebuilt when any kernel's source changes."""

from __future__ import annotations

from pathlib import Path

from vfix._kernel_cache import STAMP_NAME, refresh_kernel_cache


def _tree(root: Path) -> tuple[Path, Path]:
    """A package with a kernel file, a plain file and one cache file of each kind."""
    (root / "sub" / "__pycache__").mkdir(parents=True)
    kernel = root / "sub" / "box.py"
    kernel.write_text("from numba import njit\n\n@njit(cache=True)\ndef f(x):\n    return x\n")
    (root / "plain.py").write_text("X = 1\n")
    for name in ("box.f-4.py311.nbi", "box.f-4.py311.1.nbc"):
        (root / "sub" / "__pycache__" / name).write_text("compiled")
    return kernel, root / "sub" / "__pycache__"


def test_an_edit_of_any_kernel_file_deletes_every_cache_file(tmp_path) -> None:
    # numba keys a cached kernel on its own file only: a caller cached from another file
    # kept running the old callee (the QP cycle after an edit of the joint box).
    kernel, cache = _tree(tmp_path)
    assert refresh_kernel_cache(tmp_path) == 2  # no stamp: built from unknown sources
    assert (tmp_path / "__pycache__" / STAMP_NAME).is_file()
    (cache / "box.f-4.py311.nbi").write_text("compiled again")
    assert refresh_kernel_cache(tmp_path) == 0  # same sources: kept
    (tmp_path / "plain.py").write_text("X = 2\n")
    assert refresh_kernel_cache(tmp_path) == 0  # no kernel in it
    kernel.write_text(kernel.read_text() + "# an edit\n")
    assert refresh_kernel_cache(tmp_path) == 1 and not list(cache.glob("*.nb?"))


def test_a_folder_that_cannot_be_written_is_left_alone(tmp_path) -> None:
    _, cache = _tree(tmp_path)
    (tmp_path / "__pycache__").write_text("a file where the stamp's folder would be")
    assert refresh_kernel_cache(tmp_path) == 0  # nothing raised, nothing deleted
    assert len(list(cache.glob("*.nb?"))) == 2
