"""How the package compiles: numba options shared by every compiled function, and where numba
keeps the compiled code.

numba's on-disk cache is keyed on the modification time of the file that *defines* a compiled
function, not of the files whose functions it inlines or calls.  The closed-loop kernels call
equations from several modules, so editing ``model.py`` would leave a stale compiled
``simulate.run_kernel`` on disk.  To make that impossible the cache lives in a folder named
after a hash of the package's source files that hold compiled code (and of the numba
version): any change to one of them gives a new folder.
A user's own ``NUMBA_CACHE_DIR`` is respected as the place: the source-hash folder is made inside
it (compiled code of one set of plugins must not be loaded by a process with another).

A kernel's first compilation takes seconds; :func:`furuta._compiling.first_call` says so while
it happens.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import shutil
import time
import warnings
from importlib.metadata import entry_points
from pathlib import Path

import numba
from numba.core import types
from numba.core.errors import NumbaExperimentalFeatureWarning
from numba.extending import intrinsic

from furuta._compiling import inline_mode

#: numba options shared by every compiled function of the package.  ``error_model="numpy"``
#: lets divisions by zero give inf/nan (caught by the divergence check) instead of raising, and
#: removes a branch from every division on the hot path.
JIT = {"cache": True, "error_model": "numpy"}
#: the hot functions are inlined into their callers (no call cost, values kept in registers).
#: By default LLVM inlines them (``forceinline`` marks them ``alwaysinline``).  numba's own IR
#: inliner (``inline="always"``) re-translates and re-types every inlined body, nested bodies
#: included, at every call site: the closed-loop kernel spent 52 s of its 62 s first compilation
#: there on the 2-core development machine (docs/startup.md).  Each such function is also
#: compiled and cached on its own, so a kernel compiled later (the batch after the single run)
#: loads its callees from the cache instead of compiling them again.  ``FURUTA_INLINE=ir``
#: selects numba's inliner again (its own cache folder): its machine code is about as fast,
#: its first compilation about 3 times longer (docs/startup.md).
INLINE = inline_mode()
JIT_INLINE = {**JIT, "forceinline": True} if INLINE == "llvm" else {**JIT, "inline": "always"}
#: numba's reference counting (``_nrt``) off, for a function that takes arrays from its caller
#: and indexes them, or makes views of them that live no longer than the call, and allocates
#: no array.  With it on, every array argument and view costs an atomic increment and decrement
#: of the array's count per call, which LLVM's inlining keeps: in the batch kernel a fifth of
#: the time went there (docs/startup.md).
JIT_NORC = {**JIT, "_nrt": False}
#: an inlined function of the hot path that takes arrays (the sample's delay line and metrics,
#: the lanes' blocks); as the others under ``FURUTA_INLINE=ir``, where inlined bodies follow
#: their caller's setting
JIT_INLINE_NORC = {**JIT_INLINE, "_nrt": False} if INLINE == "llvm" else JIT_INLINE
#: the leaves (small functions whose callees, if any, are leaves too) are
#: inlined by numba's IR inliner, which is cheap for them and spares a compilation of their own
JIT_LEAF = {**JIT, "inline": "always"}

#: the LLVM function attribute that :func:`prefer_wide_vectors` sets
WIDE_VECTORS = '"prefer-vector-width"="512"'


@intrinsic
def prefer_wide_vectors(typingctx):
    """Let LLVM vectorize the loops of the calling compiled function with the widest vectors
    the CPU has (512 bits with AVX-512), not only 256 bits.

    On a CPU with AVX-512, LLVM still prefers 256-bit vectors (wider ones can lower the clock of
    some cores), and numba offers that choice only for a whole process (``NUMBA_CPU_FEATURES``).
    Called at the top of a compiled function, this sets LLVM's per-function attribute
    ``prefer-vector-width`` on it, so only that function's loops use the wider vectors.  It
    changes no result: each lane performs the same IEEE operations (no fusion, no reordering),
    only more lanes per instruction.  On a CPU without AVX-512 it changes nothing.  llvmlite
    knows only a fixed set of function attributes, so the string attribute is added to its set
    directly.  It must be called in the function that holds the loop: numba optimizes and
    vectorizes each compiled function before inlining it into its callers.  Used by the RK4
    loops of the environment and batch kernels, which it made about a quarter and a third
    faster on the development machine (docs/envs.md#speed, docs/sweeps.md)."""

    def codegen(context, builder, signature, args):
        set.add(builder.function.attributes, WIDE_VECTORS)
        return context.get_dummy_value()

    return types.none(), codegen


#: swing-up laws from other packages: ``module:Class`` entries in this environment variable
#: (comma-separated) and in the entry-point group below (:mod:`furuta.control.laws`)
PLUGIN_ENV = "FURUTA_CONTROLLER_PLUGINS"
ENTRY_POINT_GROUP = "furuta.controllers"


def plugin_specs() -> list[str]:
    """The ``module:Class`` names of the controller plugins, environment variable first."""
    specs = [s.strip() for s in os.environ.get(PLUGIN_ENV, "").split(",") if s.strip()]
    specs += [ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)]
    return list(dict.fromkeys(specs))


def controller_plugins(python: bool = False) -> tuple[type, ...]:
    """The plugin swing-up law classes, imported (see :mod:`furuta.control.laws`); with
    ``python``, the plugins that are Python controllers instead (:mod:`furuta.control.external`:
    a class or function with a ``name`` and a ``step`` method or a call, not compiled)."""
    out = []
    for spec in plugin_specs():
        mod, _, name = spec.partition(":")
        try:
            cls = getattr(importlib.import_module(mod), name)
        except (ImportError, AttributeError) as exc:
            raise ImportError(f"furuta: controller plugin {spec!r} cannot be loaded: {exc}"
                              ) from None
        compiled = (getattr(cls, "compiled_voltage", None) is not None
                    or getattr(cls, "compiled_step", None) is not None)
        law = hasattr(cls, "compiled_voltage")  # a SwingLaw, compiled or not
        if isinstance(cls, type):  # a class: its instances step, or are called
            stepped = callable(getattr(cls, "step", None)) or "__call__" in vars(cls)
        else:
            stepped = callable(cls)
        if not getattr(cls, "name", "") or not (compiled or (stepped and not law)):
            raise ImportError(f"furuta: controller plugin {spec!r} is neither a swing-up law "
                              "(a SwingLaw with a name and a compiled voltage) nor a Python "
                              "controller (a name and a step(t, y) method or a call)")
        if compiled != python:
            out.append(cls)
    return tuple(out)


def source_hash() -> str:
    """Hash of the package's sources that hold compiled code (``njit`` or ``@intrinsic``), of
    the controller plugins' modules, of the numba version and of the inline mode
    (``FURUTA_INLINE``); well under 1 ms without plugins."""
    h = hashlib.sha1(numba.__version__.encode() + INLINE.encode())
    root = Path(__file__).parent
    for path in sorted(root.rglob("*.py")):
        text = path.read_bytes()
        if b"njit" in text or b"@intrinsic" in text:
            h.update(str(path.relative_to(root)).encode())
            h.update(text)
    for spec in plugin_specs():
        h.update(spec.encode())
        try:
            origin = importlib.util.find_spec(spec.partition(":")[0]).origin
            h.update(Path(origin).read_bytes())
        except (ImportError, AttributeError, OSError, TypeError, ValueError):
            pass  # reported when the plugin is loaded
    return h.hexdigest()[:16]


def configure() -> str | None:
    """Point numba's cache at a source-hash folder and return it.

    The folder is in ``NUMBA_CACHE_DIR`` when the user set it, else in the user's cache folder.
    The hash covers the controller plugins: a kernel compiled with a plugin's law in its dispatch
    cannot be loaded by a process without it.

    Also silences numba's notice that the dispatch over the law registry uses an experimental
    feature (first-class functions in :func:`furuta.control.laws.swing_voltage`)."""
    warnings.filterwarnings("ignore", category=NumbaExperimentalFeatureWarning)
    user = os.environ.get("NUMBA_CACHE_DIR")
    base = Path(user) if user else (
        Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "furuta")
    target = base / f"numba-{source_hash()}"
    try:
        target.mkdir(parents=True, exist_ok=True)
        probe = target / ".write-test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError:
        return None  # not writable: numba falls back to its own locations
    numba.config.CACHE_DIR = str(target)
    if not user:  # a folder of the user's own is left as it is
        _prune(base, keep=target)
    return str(target)


def _prune(base: Path, keep: Path, max_age_s: float = 3 * 86400) -> None:
    """Remove cache folders of other source versions not used for a few days."""
    now = time.time()
    for d in base.glob("numba-*"):
        try:
            if d != keep and now - d.stat().st_mtime > max_age_s:
                shutil.rmtree(d, ignore_errors=True)
        except OSError:
            pass


configure()  # at import: every module with compiled code imports this one first
