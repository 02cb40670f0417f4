"""Numba's on-disk cache of the package's kernels, kept consistent with their source.

Numba keys a cached kernel on the timestamp of its own file only: a kernel that calls a kernel
of another file keeps the compiled callee after that file changes. That happens with an editable
install (the README's) after ``git pull``, or after any edit: the caller then runs the old callee
without a warning (measured: ``stochastic.increment`` kept an old ``noise.gradient_velocities``).
:func:`ensure_fresh`, run when the package is imported, clears the package's numba cache files
(``__pycache__/*.nbi``, ``*.nbc``) whenever a file holding kernels changed since they were kept,
recorded as a stamp of those files' names, sizes and modification times in :data:`STAMP`.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

#: The stamp of the kernel files that the cache files were kept for, in the package's __pycache__.
STAMP = "kernel-sources.stamp"
#: What marks a file as holding kernels: it imports numba (kernels, overloads, inlined functions).
MARK = re.compile(rb"^\s*(from|import) numba\b", re.M)


def kernel_stamp(root: Path) -> str:
    """A digest of the names, sizes and modification times of the files under ``root`` holding
    kernels (they import numba: :data:`MARK`)."""
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        if MARK.search(path.read_bytes()):
            stat = path.stat()
            digest.update(f"{path.relative_to(root)} {stat.st_size} {stat.st_mtime_ns}\n".encode())
    return digest.hexdigest()


def ensure_fresh(root: Path | None = None) -> bool:
    """Clear numba's cache files under ``root`` (default: this package) if its kernel files
    changed since the stamp (or there is none), then record the stamp. True if they were cleared.
    A read-only install (numba then caches elsewhere, and an upgrade replaces every file) is left
    as it is."""
    root = Path(__file__).parent if root is None else root
    stamp = kernel_stamp(root)
    marker = root / "__pycache__" / STAMP
    try:
        if marker.read_text() == stamp:
            return False
    except OSError:
        pass
    import tempfile

    try:
        for pattern in ("*.nbi", "*.nbc"):
            for path in root.rglob(f"__pycache__/{pattern}"):
                path.unlink(missing_ok=True)
        marker.parent.mkdir(exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=marker.parent, prefix=".stamp-")
        with os.fdopen(fd, "w") as handle:
            handle.write(stamp)
        os.replace(tmp, marker)
    except OSError:
        return False
    return True
