"""Where numba keeps the package's compiled code.

numba's on-disk cache is keyed on the modification time of the file that *defines* a compiled
function, not of the files whose functions it inlines or calls.  The closed-loop kernels call
equations from several modules, so editing ``model.py`` would leave a stale compiled
``simulate.run_kernel`` on disk.  To make that impossible the cache lives in a folder named
after a hash of the package's source files that hold compiled code (and of the numba
version): any change to one of them gives a new folder.
A user's own ``NUMBA_CACHE_DIR`` is respected.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path


def source_hash() -> str:
    """Hash of the package's sources that hold compiled code (``njit`` or ``@intrinsic``),
    plus the numba version; a few small files, well under 1 ms."""
    import numba

    h = hashlib.sha1(numba.__version__.encode())
    root = Path(__file__).parent
    for path in sorted(root.rglob("*.py")):
        text = path.read_bytes()
        if b"njit" in text or b"@intrinsic" in text:
            h.update(str(path.relative_to(root)).encode())
            h.update(text)
    return h.hexdigest()[:16]


def configure() -> str | None:
    """Point numba's cache at a source-hash folder unless the user chose one; return it."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return None
    import numba

    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "furuta"
    target = base / f"numba-{source_hash()}"
    try:
        target.mkdir(parents=True, exist_ok=True)
        probe = target / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError:
        return None  # not writable: numba falls back to its own locations
    numba.config.CACHE_DIR = str(target)
    _prune(base, keep=target)
    return str(target)


def _prune(base: Path, keep: Path, max_age_s: float = 3 * 86400) -> None:
    """Remove cache folders of other source versions not used for a few days."""
    import shutil
    import time

    now = time.time()
    for d in base.glob("numba-*"):
        try:
            if d != keep and now - d.stat().st_mtime > max_age_s:
                shutil.rmtree(d, ignore_errors=True)
        except OSError:
            pass
