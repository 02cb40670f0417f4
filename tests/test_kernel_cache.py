"""Numba's cache kept consistent with the kernels' source (shapeflow._kernel_cache): a cached
kernel keeps an old compiled callee from another file unless the cache is cleared."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import shapeflow
from shapeflow._kernel_cache import STAMP, ensure_fresh, kernel_stamp

CALLEE = "from numba import njit\n\n\n@njit(cache=True)\ndef value():\n    return {}\n"
CALLER = "from numba import njit\n\nfrom callee import value\n\n\n@njit(cache=True)\ndef twice():\n    return 2 * value()\n"


def _package(root: Path, constant: int) -> None:
    root.mkdir(exist_ok=True)
    (root / "callee.py").write_text(CALLEE.format(constant))
    (root / "caller.py").write_text(CALLER)


def _twice(root: Path, fresh: bool) -> int:
    """caller.twice() in a new process (numba's cache loaded from disk), after ensure_fresh if asked."""
    code = textwrap.dedent(f"""
        import sys
        from pathlib import Path
        sys.path.insert(0, {str(root)!r})
        from shapeflow._kernel_cache import ensure_fresh
        if {fresh}:
            ensure_fresh(Path({str(root)!r}))
        from caller import twice
        print(twice())
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return int(done.stdout.split()[-1])


def _bump(path: Path, text: str) -> None:
    """Rewrite ``path`` with a later modification time (as a git pull or an edit does)."""
    before = path.stat().st_mtime_ns
    path.write_text(text)
    os.utime(path, ns=(before + 10**9, before + 10**9))


def test_a_changed_callee_reaches_its_cached_caller_only_through_ensure_fresh(tmp_path):
    plain, fresh = tmp_path / "plain", tmp_path / "fresh"
    for root in (plain, fresh):
        _package(root, 1)
        assert _twice(root, fresh=root == fresh) == 2
        _bump(root / "callee.py", CALLEE.format(5))
    assert _twice(plain, fresh=False) == 2  # numba alone: the caller's cache keeps the old callee
    assert _twice(fresh, fresh=True) == 10


def test_the_cache_is_cleared_when_a_kernel_file_changes_and_kept_otherwise(tmp_path):
    _package(tmp_path, 1)
    (tmp_path / "plain.py").write_text('"""Not compiled by numba."""\nX = 1\n')  # numba in its text, not imported
    cache = tmp_path / "__pycache__"
    cache.mkdir()

    def cached() -> list[Path]:
        for name in ("callee.value-4.py311.nbi", "callee.value-4.py311.1.nbc"):
            (cache / name).touch()
        return sorted(cache.glob("*.nb*"))

    files = cached()
    assert ensure_fresh(tmp_path) and not any(p.exists() for p in files)  # no stamp yet: cleared once
    assert (cache / STAMP).read_text() == kernel_stamp(tmp_path)
    files = cached()
    assert not ensure_fresh(tmp_path) and all(p.exists() for p in files)
    _bump(tmp_path / "plain.py", '"""Not compiled by numba."""\nX = 2\n')  # no kernels there
    assert not ensure_fresh(tmp_path) and all(p.exists() for p in files)
    _bump(tmp_path / "callee.py", CALLEE.format(3))
    assert ensure_fresh(tmp_path) and not any(p.exists() for p in files)


def test_importing_the_package_records_the_stamp_of_its_kernels():
    root = Path(shapeflow.__file__).parent
    assert (root / "__pycache__" / STAMP).read_text() == kernel_stamp(root)
