"""Keeps numba's on-disk cache of vfix's compiled kernels in step with their sources.

numba keys a cached kernel on its own file only. A kernel that calls a kernel of another
file carries a compiled copy of the callee, so after an edit of the callee's file it
would go on running the old code: here, an edit of the joint box's bounds left the QP
cycle reading its parameters with the old layout. So the cache files are deleted
whenever the sources of the kernels (every file that uses ``njit``) change, before any
kernel is loaded; numba then compiles everything again, once.

Only the cache next to the sources is handled (numba's default where the package is
writable: a checkout). An installed package is not edited in place, and a reinstall
rewrites every file, which numba notices; with ``NUMBA_CACHE_DIR`` set, clear that folder
after editing a kernel.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from vfix._log import logger

#: Name of the file in the package's ``__pycache__`` that holds the digest of the sources
#: the cache was built from.
STAMP_NAME = "numba_kernel_sources.sha1"


def kernel_sources_digest(root: Path) -> str:
    """SHA-1 over the relative path and text of every ``.py`` file below ``root`` that
    uses ``njit``, in path order.
    """
    digest = hashlib.sha1()
    for path in sorted(root.rglob("*.py")):
        text = path.read_bytes()
        if b"njit" in text:
            digest.update(str(path.relative_to(root)).encode() + b"\0" + text)
    return digest.hexdigest()


def refresh_kernel_cache(root: Path) -> int:
    """Delete numba's cache files below ``root`` unless they were built from the current
    sources (the stamp in ``root/__pycache__`` says so); returns how many were deleted.
    A folder that cannot be written is left alone.
    """
    stamp = root / "__pycache__" / STAMP_NAME
    digest = kernel_sources_digest(root)
    try:
        if stamp.read_text() == digest:
            return 0
    except OSError:  # no stamp yet: a fresh checkout, or a cache from before the stamp
        pass
    stale = [p for p in root.rglob("__pycache__/*") if p.suffix in (".nbi", ".nbc")]
    try:
        stamp.parent.mkdir(exist_ok=True)
        partial = stamp.with_name(f"{STAMP_NAME}.{os.getpid()}")
        partial.write_text(digest)  # first: where it cannot be written, nothing is deleted
        for path in stale:
            path.unlink(missing_ok=True)
        partial.replace(stamp)  # atomic: a process starting now reads one digest or none
    except OSError as e:
        logger.debug("numba kernel cache below %s not refreshed: %s", root, e)
        return 0
    if stale:
        logger.info("kernel sources changed: %d numba cache files deleted", len(stale))
    return len(stale)
