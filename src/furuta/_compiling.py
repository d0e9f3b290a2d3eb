"""What a user sees while a kernel compiles (a light module: the command line imports it before
it knows whether the command computes anything).

The first call of a compiled kernel in a process either loads it from the cache (well under a
second) or, once per machine and source version, compiles it (seconds).  :func:`first_call`
wraps such a call: when it lasts longer than :data:`NOTICE_AFTER_S` it is a compilation, and one
line says what is compiled, that it happens once and about how long it takes; a second line
gives the time it took.  The lines go to the stream set by :func:`notify_compilations` (the
command line sets standard error when it is a terminal); scripts and the library stay silent
unless they ask.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO

#: how the hot compiled functions are inlined (``FURUTA_INLINE``, :data:`furuta._jit.JIT_INLINE`):
#: by LLVM (the default, fast to compile) or by numba's IR inliner (faster batch code)
INLINE_ENV = "FURUTA_INLINE"
INLINE_MODES = ("llvm", "ir")


def inline_mode() -> str:
    """The inline mode chosen by ``FURUTA_INLINE`` (empty: ``llvm``); ValueError otherwise."""
    raw = os.environ.get(INLINE_ENV, "")
    mode = raw.strip().lower() or INLINE_MODES[0]
    if mode not in INLINE_MODES:
        raise ValueError(f"{INLINE_ENV} must be one of {', '.join(INLINE_MODES)}, got {raw!r}")
    return mode


#: a first call that lasts longer than this is a compilation (a cache load takes < 0.5 s)
NOTICE_AFTER_S = 1.0

#: compile time of each kernel on an empty cache [s], measured on the 2-core development machine
#: (2-vCPU Xeon @ 2.0 GHz, 2026-12-17, ``furuta bench --startup`` measures them on any machine);
#: a kernel compiled after another loads the callees they share from the cache
COMPILE_S = {
    "the model for complex numbers": 3.0,
    "the closed-loop kernel": 15.0,
    "the batch kernel": 8.0,
    "the environment kernel": 10.0,
    "the identification kernel": 6.0,
}

_STREAM: list[TextIO | None] = [None]


def notify_compilations(stream: TextIO | None) -> None:
    """Send the compilation notices to ``stream`` (``None``: no notices, the default)."""
    _STREAM[0] = stream


@contextmanager
def first_call(what: str, *, kernel=None, stream: TextIO | None = None,
               after_s: float = NOTICE_AFTER_S) -> Iterator[None]:
    """Around the first call of the kernel ``what`` (a key of :data:`COMPILE_S`) in this
    process: announce it on ``stream`` (default: the one set by :func:`notify_compilations`)
    if it lasts longer than ``after_s``.  With ``kernel`` (its dispatcher), nothing happens once
    it has a compiled signature in this process."""
    out = stream if stream is not None else _STREAM[0]
    if out is None or (kernel is not None and kernel.signatures):
        yield
        return
    shown = threading.Event()
    lock = threading.Lock()
    ended = [False]
    about = COMPILE_S.get(what)
    hint = f", about {about:.0f} s on a 2-core machine" if about else ""

    def announce() -> None:
        with lock:
            if ended[0]:
                return
            out.write(f"furuta: compiling {what}, once per machine{hint} ...\n")
            out.flush()
            shown.set()

    t0 = time.perf_counter()
    timer = threading.Timer(after_s, announce)
    timer.daemon = True
    timer.start()
    ok = False
    try:
        yield
        ok = True
    finally:
        with lock:
            ended[0] = True
        timer.cancel()
        if shown.is_set() and ok:  # after a failure, the failure speaks for itself
            out.write(f"furuta: compiled {what} in {time.perf_counter() - t0:.1f} s "
                      "(kept in the cache for the next runs)\n")
            out.flush()
