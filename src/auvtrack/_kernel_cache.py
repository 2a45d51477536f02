"""Stale compiled kernels: numba's on-disk cache is invalidated per source file, not per
call graph.

numba keys a cached function on its own file's modification time and size. A kernel that
calls kernels of other files (the integrators call the loop's right-hand side, which inlines
the plant, the laws and the thruster chains) keeps its compiled code when only a callee's
file changes: after an edit of ``sim/loop.py`` the cached ``rk4_run`` still ran the old
right-hand side (found while adding a controller code: it wrote a PID's derivative past the
end of a 12-state vector, a memory corruption that crashed the interpreter later). A
wheel installed or upgraded by pip rewrites every file, so that case is safe; an editable
checkout that someone edits is not.

:func:`drop_stale` is called once when auvtrack is imported, before any kernel is defined:
it fingerprints the package's sources (path, size and modification time of every ``.py``
file) and, when the fingerprint differs from the one stored beside the cache, deletes the
package's cached kernels (``*.nbi``, ``*.nbc`` in its ``__pycache__`` folders) so that they
are compiled again from the sources as they are.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

#: The fingerprint of the sources the cached kernels were compiled from.
STAMP = "auvtrack-kernels.stamp"


def fingerprint(root: Path) -> str:
    """SHA-256 of (relative path, size, mtime in ns) of every ``.py`` file under ``root``."""
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        st = p.stat()
        h.update(f"{p.relative_to(root)}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return h.hexdigest()


def drop_stale(root: Path) -> bool:
    """Delete the cached kernels under ``root`` when its sources changed since they were
    stamped; True when it deleted (or found nothing to keep). A read-only installation is
    left alone (pip rewrote every file, which invalidates numba's cache by itself)."""
    stamp = root / "__pycache__" / STAMP
    now = fingerprint(root)
    try:
        if stamp.read_text() == now:
            return False
    except OSError:
        pass
    try:
        for cached in [*root.rglob("*.nbi"), *root.rglob("*.nbc")]:
            if cached.parent.name == "__pycache__":
                cached.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        tmp = stamp.with_name(f"{STAMP}.{id(now)}.tmp")
        tmp.write_text(now)
        tmp.replace(stamp)
    except OSError:
        return False
    return True
