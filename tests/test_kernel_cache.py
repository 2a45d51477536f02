"""Cached kernels of edited sources are dropped (auvtrack._kernel_cache): numba invalidates
per file, so a kernel whose callee's file changed would keep running the old callee."""

from __future__ import annotations

import os
from pathlib import Path

from auvtrack._kernel_cache import STAMP, drop_stale, fingerprint


def _package(tmp_path: Path) -> Path:
    root = tmp_path / "pkg"
    (root / "sim" / "__pycache__").mkdir(parents=True)
    (root / "sim" / "loop.py").write_text("x = 1\n")
    (root / "sim" / "integrators.py").write_text("y = 2\n")
    return root


def _cached(root: Path) -> list[Path]:
    files = [root / "sim" / "__pycache__" / n for n in ("integrators.rk4_run-1.py311.nbi",
                                                       "integrators.rk4_run-1.py311.1.nbc")]
    for f in files:
        f.write_bytes(b"compiled")
    return files


def test_an_edit_of_any_source_drops_every_cached_kernel(tmp_path: Path) -> None:
    root = _package(tmp_path)
    files = _cached(root)
    assert drop_stale(root)  # no stamp yet: nothing is known to be current
    assert not any(f.exists() for f in files)
    assert (root / "__pycache__" / STAMP).read_text() == fingerprint(root)
    files = _cached(root)
    assert not drop_stale(root)  # unchanged sources: the cache stays
    assert all(f.exists() for f in files)
    # an edit of the callee's file (not the cached function's own) drops it
    loop = root / "sim" / "loop.py"
    loop.write_text("x = 3\n")
    os.utime(loop, ns=(loop.stat().st_atime_ns, loop.stat().st_mtime_ns + 10**9))
    assert drop_stale(root)
    assert not any(f.exists() for f in files)
    # other files in the cache folders are not touched
    keep = root / "sim" / "__pycache__" / "loop.cpython-311.pyc"
    keep.write_bytes(b"pyc")
    (root / "new.py").write_text("z = 0\n")
    assert drop_stale(root) and keep.exists()


def test_the_package_itself_is_stamped_current_after_import() -> None:
    import auvtrack

    root = Path(auvtrack.__file__).resolve().parent
    stamp = root / "__pycache__" / STAMP
    if os.access(root, os.W_OK):
        assert stamp.read_text() == fingerprint(root)
        assert not drop_stale(root)
