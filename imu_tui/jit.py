"""Optional numba compilation of the per-sample loops, in one place.

``compiled(fn, helpers)`` returns ``fn`` compiled with ``numba.njit`` when numba
can be imported (and ``IMU_TUI_NO_NUMBA`` is unset or ``0``), else ``fn`` itself:
the plain Python function and the compiled one compute the same numbers.
``helpers`` are the small functions ``fn`` calls; they are registered with
``numba.extending.register_jitable(inline="always")`` first, so the compiled loop
calls compiled (inlined) helpers while the plain loop keeps calling the very same
Python functions.

Compiled code is cached on disk (``cache=True``: numba writes next to the
package, or into ``NUMBA_CACHE_DIR``). Where no cache folder can be written,
the loop is compiled in memory instead (every run compiles again) and
``notes()`` says so once; never a traceback.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable

_COMPILED: dict[Callable, Callable] = {}
_REGISTERED: set[Callable] = set()
_NOTES: list[str] = []


def numba_available() -> bool:
    """True when numba can be imported and is not disabled by ``IMU_TUI_NO_NUMBA``."""
    if os.environ.get("IMU_TUI_NO_NUMBA", "") not in ("", "0"):
        return False
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def notes() -> tuple[str, ...]:
    """One-line notes about compilation (e.g. the cache could not be written)."""
    return tuple(_NOTES)


def _note(text: str) -> None:
    if text not in _NOTES:
        _NOTES.append(text)


def compiled(fn: Callable, helpers: Iterable[Callable] = (), **options: object) -> Callable:
    """``fn`` compiled with numba (``nogil=True``, cached) if available, else ``fn``.

    ``helpers``: functions ``fn`` calls (registered with ``register_jitable``
    first, not inlined: inlining at numba's IR level bought no speed here and
    raised warnings). ``options``: further ``numba.njit`` options (e.g.
    ``error_model``), for the helpers too.
    The result is memoised per ``fn``.
    """
    if fn in _COMPILED:
        return _COMPILED[fn]
    if not numba_available():
        return fn
    import numba
    from numba.extending import register_jitable

    cache = True
    for h in helpers:
        if h in _REGISTERED:
            continue
        try:
            register_jitable(cache=True, nogil=True)(h)
        except RuntimeError:  # no writable cache location for the helper
            register_jitable(inline="always", nogil=True)(h)
        _REGISTERED.add(h)
    try:
        fast = numba.njit(cache=cache, nogil=True, **options)(fn)
    except RuntimeError as exc:  # "cannot cache function ...: no locator available"
        _note(f"numba: compiled code cannot be cached ({exc}); compiling in memory each run")
        fast = numba.njit(nogil=True, **options)(fn)
    _COMPILED[fn] = fast
    return fast
