"""Optional numba compilation of the per-sample loops, in one place.

``compiled(fn, helpers)`` returns ``fn`` compiled with ``numba.njit`` when numba
can be imported (and ``IMU_TUI_NO_NUMBA`` is unset or ``0``), else ``fn`` itself:
the plain Python function and the compiled one compute the same numbers.
``helpers`` are the small functions ``fn`` calls; they are registered with
``numba.extending.register_jitable(inline="always")`` first, so the compiled loop
calls compiled (inlined) helpers while the plain loop keeps calling the very same
Python functions.

Compiled code is cached on disk (``cache=True``: numba writes next to the
package, or into ``NUMBA_CACHE_DIR``, or the user's cache folder). Whether it
can is probed before compiling (numba otherwise fails only when a caller is
compiled, with a traceback): where none of numba's folders can be written, a
private folder under the system's temporary folder is used
(``imu-tui-numba-UID``, owned by the user and closed to others); where that
fails too, the loops are compiled in memory (every run compiles again). Either
way one note goes to stderr (``notes()`` keeps it); never a traceback.

Start-up: numba is imported on the first ``compiled`` call only. Its import probes
scipy's BLAS (``scipy.linalg``, 0.2 s) when scipy is installed; none of the
loops uses BLAS (explicit loops only), so scipy is kept out of that import
(``_import_numba``). ``use_compiled(False)`` makes ``compiled`` return the plain
functions for the rest of the process: ``--batch`` does so for short files,
where numba's fixed start-up (import and loading the cached code, about 1 s)
costs more than running the loops uncompiled (the numbers are the same).
"""

from __future__ import annotations

import os
import stat
import sys
import tempfile
from collections.abc import Callable, Iterable

_COMPILED: dict[Callable, Callable] = {}
_REGISTERED: set[Callable] = set()
_NOTES: list[str] = []
_CACHE: dict[str, bool] = {}  # file -> numba can cache functions of it
_PLAIN: list[bool] = [False]  # use_compiled(False) was called


def use_compiled(flag: bool) -> bool:
    """``flag`` False: ``compiled`` returns the plain functions (and
    ``numba_available`` is False) from now on in this process; True: back to the
    default (compile when numba is available). Returns the previous setting."""
    previous = not _PLAIN[0]
    _PLAIN[0] = not flag
    return previous


def _import_numba() -> object:
    """``import numba`` without letting it import scipy (see the module doc): while
    numba is imported, ``scipy`` reads as missing unless something imported it
    already; numba then records that it has no BLAS, which none of the loops needs."""
    if "numba" in sys.modules:
        return sys.modules["numba"]
    hide = "scipy" not in sys.modules
    if hide:
        sys.modules["scipy"] = None  # type: ignore[assignment]  # import scipy -> ImportError
    try:
        import numba
        import numba.np.arraymath  # noqa: F401  # (where the probe is; numba loads it later)
    finally:
        if hide and sys.modules.get("scipy", 0) is None:
            del sys.modules["scipy"]
    return numba


def numba_available() -> bool:
    """True when numba can be imported and is not disabled by ``IMU_TUI_NO_NUMBA``
    (or ``use_compiled(False)``)."""
    if _PLAIN[0] or os.environ.get("IMU_TUI_NO_NUMBA", "") not in ("", "0"):
        return False
    try:
        _import_numba()
    except ImportError:
        return False
    return True


def notes() -> tuple[str, ...]:
    """One-line notes about compilation (e.g. the cache could not be written)."""
    return tuple(_NOTES)


def _note(text: str) -> None:
    if text not in _NOTES:
        _NOTES.append(text)
        if sys.stderr is not None:
            print(f"note: {text}", file=sys.stderr)


def _cacheable(fn: Callable) -> bool:
    """True when numba finds a writable folder for ``fn``'s compiled code (probed once
    per source file)."""
    from numba.core.caching import FunctionCache

    key = fn.__code__.co_filename
    if key not in _CACHE:
        try:
            FunctionCache(fn)  # finds a locator: makes the folder, writes a test file
            _CACHE[key] = True
        except (RuntimeError, OSError):
            _CACHE[key] = False
    return _CACHE[key]


def _private_prefix() -> str:
    return os.path.join(tempfile.gettempdir(), "imu-tui-numba-")


def private_cache_folder() -> str | None:
    """``TMPDIR/imu-tui-numba-UID``, made if missing; None unless it is a folder owned by
    this user and closed to others (compiled code is loaded from it)."""
    folder = f"{_private_prefix()}{os.getuid()}"
    try:
        os.makedirs(folder, mode=0o700, exist_ok=True)
        st = os.lstat(folder)
    except OSError:
        return None
    ok = stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid() and not st.st_mode & 0o077
    return folder if ok else None


def _use_cache(funcs: list[Callable]) -> bool:
    """Whether to compile ``funcs`` with ``cache=True``: numba's own folders, else the
    private folder (numba's ``CACHE_DIR`` pointed at it), else no (compile in memory)."""
    if all(_cacheable(f) for f in funcs):
        return True
    import numba

    tried = numba.config.CACHE_DIR.startswith(_private_prefix())
    folder = None if tried else private_cache_folder()
    if folder is not None:
        numba.config.CACHE_DIR = folder
        _CACHE.clear()
        if all(_cacheable(f) for f in funcs):
            _note(f"numba: the package's folder is not writable; compiled code cached in {folder}")
            return True
        try:
            os.rmdir(folder)  # (only when empty: made here for nothing)
        except OSError:
            pass
    _note("numba: no folder can hold compiled code; compiling in memory each run (slower start)")
    return False


def cold() -> bool:
    """True when a loop ``compiled`` returned has neither compiled code in memory nor
    an index in numba's cache: its first call compiles it (seconds), not loads it."""
    for fast in _COMPILED.values():
        if getattr(fast, "signatures", None):
            continue
        cache_file = getattr(getattr(fast, "_cache", None), "_cache_file", None)
        index = getattr(cache_file, "_index_path", None)
        if index is None or not os.path.exists(index):
            return True
    return False


def compiled(fn: Callable, helpers: Iterable[Callable] = (), **options: object) -> Callable:
    """``fn`` compiled with numba (``nogil=True``, cached) if available, else ``fn``.

    ``helpers``: functions ``fn`` calls (registered with ``register_jitable``
    first, not inlined: inlining at numba's IR level bought no speed here and
    raised warnings). ``options``: further ``numba.njit`` options (e.g.
    ``error_model``), for the helpers too.
    The result is memoised per ``fn``.
    """
    if _PLAIN[0]:
        return fn
    if fn in _COMPILED:
        return _COMPILED[fn]
    if not numba_available():
        return fn
    import numba
    from numba.extending import register_jitable

    helpers = list(helpers)
    cache = _use_cache([fn, *(h for h in helpers if h not in _REGISTERED)])
    for h in helpers:
        if h not in _REGISTERED:
            register_jitable(cache=cache, nogil=True)(h)
            _REGISTERED.add(h)
    fast = numba.njit(cache=cache, nogil=True, **options)(fn)
    _COMPILED[fn] = fast
    return fast
