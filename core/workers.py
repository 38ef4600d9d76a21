"""Row-parallel maps on a small thread pool, for the batched stages of the skeleton build.

The stages that work on independent rows (candidate sets, lines) spend their time in numpy's
array loops, LAPACK and embree, which all release the GIL, so threads run them side by side.
Each part sees a contiguous slice of the rows and the parts are returned in order, so a
parallel run gives exactly the arrays of a serial one. A map started inside a worker runs
serially in that worker (no nested pools).

The number of threads is the CPUs this process may use, or the environment variable
``VISIBILITY_SKELETON_THREADS`` (1 = serial), read on each map. While parts run side by side,
numpy's OpenBLAS (when it can be found) is held to one thread of its own, so that its spinning
helpers do not take the cores from the parts.
"""
from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

_local = threading.local()
_ROW_SCALE = 1.0          # scales every min_rows; tests set 0 to split even tiny maps into parts
_pool = None
_pool_size = 0
_lock = threading.Lock()


def n_threads() -> int:
    """Threads a map may use: ``VISIBILITY_SKELETON_THREADS`` if set (at least 1), else the
    CPUs available to this process."""
    env = os.environ.get("VISIBILITY_SKELETON_THREADS", "").strip()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            raise ValueError(f"VISIBILITY_SKELETON_THREADS must be an integer, not {env!r}") from None
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _executor(k: int) -> ThreadPoolExecutor:
    global _pool, _pool_size
    with _lock:
        if _pool is None or _pool_size != k:
            if _pool is not None:
                _pool.shutdown(wait=False)
            _pool = ThreadPoolExecutor(max_workers=k, thread_name_prefix="visibility-skeleton")
            _pool_size = k
        return _pool


_blas = False             # numpy's OpenBLAS (set, get) thread-count functions, None if not found
_blas_users = 0
_blas_saved = 0


def _openblas():
    """numpy's OpenBLAS thread-count functions (set, get), or None where they cannot be found
    (another BLAS, another platform): among the libraries this process has loaded where it can
    list them (Linux), else in the folders numpy's wheels put it in (opening a library numpy
    has loaded gives numpy's own)."""
    global _blas
    if _blas is not False:
        return _blas
    _blas = None
    try:
        import ctypes
        import glob
        try:
            with open("/proc/self/maps") as f:
                paths = sorted({ln.split()[-1] for ln in f if "openblas" in ln and "/" in ln})
        except OSError:
            here = os.path.dirname(np.__file__)
            paths = [p for pat in ("../numpy.libs/*openblas*", ".dylibs/*openblas*", ".libs/*openblas*")
                     for p in sorted(glob.glob(os.path.join(here, pat)))]
        for path in paths:
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            for pre in ("openblas_", "scipy_openblas_"):
                for suf in ("64_", "", "_64"):
                    s = getattr(lib, f"{pre}set_num_threads{suf}", None)
                    g = getattr(lib, f"{pre}get_num_threads{suf}", None)
                    if s is not None and g is not None:
                        s.argtypes, s.restype, g.restype = [ctypes.c_int], None, ctypes.c_int
                        _blas = (s, g)
                        return _blas
    except Exception:                # never let the search stop a build
        _blas = None
    return _blas


def _blas_enter():
    global _blas_users, _blas_saved
    fns = _openblas()
    if fns is None:
        return
    with _lock:
        if _blas_users == 0:
            _blas_saved = fns[1]()
            fns[0](1)
        _blas_users += 1


def _blas_exit():
    global _blas_users
    fns = _openblas()
    if fns is None:
        return
    with _lock:
        _blas_users -= 1
        if _blas_users == 0 and _blas_saved > 1:
            fns[0](_blas_saved)


def _run(fn, sl):
    _local.inside = True
    try:
        return fn(sl)
    finally:
        _local.inside = False


def map_rows(fn, n: int, min_rows: int = 1024, per_thread: int = 2, done=None) -> list:
    """``[fn(slice) for contiguous slices covering range(n)]``, in order.

    Runs on up to :func:`n_threads` threads, in about ``per_thread`` parts each (rows can cost
    unevenly), none smaller than ``min_rows``; serially when that leaves one part or when called
    from inside a worker. ``done(fraction)`` is called on the calling thread as parts finish in
    order (a progress tick; an exception it raises, e.g. a cancel, stops the parts not started
    and is re-raised)."""
    k = n_threads()
    parts = min(k * per_thread, n // max(int(min_rows * _ROW_SCALE), 1))
    if k <= 1 or parts <= 1 or getattr(_local, "inside", False):
        out = [fn(slice(0, n))]
        if done:
            done(1.0)
        return out
    bounds = np.linspace(0, n, parts + 1).round().astype(np.int64)
    pool = _executor(k)
    _blas_enter()
    try:
        return _gather(pool, fn, bounds, parts, done)
    finally:
        _blas_exit()


def _gather(pool, fn, bounds, parts, done):
    futures = [pool.submit(_run, fn, slice(int(a), int(b))) for a, b in zip(bounds[:-1], bounds[1:])]
    out = []
    try:
        for i, f in enumerate(futures):
            out.append(f.result())
            if done:
                done((i + 1) / parts)
    except BaseException:
        for f in futures:
            f.cancel()
        for f in futures:          # let the running parts finish before the caller goes on
            if not f.cancelled():
                try:
                    f.result()
                except BaseException:
                    pass
        raise
    return out


def map_blocks(block, n: int, step: int, done=None) -> list:
    """``[block(r0, b) for r0 in range(0, n, step)]`` (b = rows in that block, at most
    ``step``), in order: blocks of rows bounded in memory, split among threads as
    :func:`map_rows` splits rows."""
    step = max(int(step), 1)

    def part(sl):                  # blocks sl of the n / step: the same blocks on any threads
        return [block(k * step, min(step, n - k * step)) for k in range(sl.start, sl.stop)]

    return [y for p in map_rows(part, -(-n // step), min_rows=1, done=done) for y in p]


def join_columns(parts: list, empty=None):
    """Parts that are each a tuple of arrays (the same columns), joined column by column in
    order: a map's parts put back into one result; ``empty`` when there are no parts."""
    if not parts:
        return empty
    if len(parts) == 1:
        return parts[0]
    return tuple(np.concatenate(x) for x in zip(*parts))


def map_dealt(fn, n: int, min_rows: int = 1024) -> list:
    """``[fn(rows) for one index array per thread]``, the rows 0..n-1 dealt out in turn (part
    i holds i, i + k, i + 2k, ...), so that rows whose cost bunches up along their order are
    shared evenly; none smaller than ``min_rows``, with the threads and nesting rule of
    :func:`map_rows`. For callers whose result does not depend on the split."""
    parts = max(1, min(n_threads(), n // max(int(min_rows * _ROW_SCALE), 1)))
    if parts == 1 or getattr(_local, "inside", False):
        return [fn(np.arange(n))]
    return map_items(fn, [np.arange(i, n, parts) for i in range(parts)])


def map_items(fn, items: list, done=None) -> list:
    """``[fn(x) for x in items]`` in order, one item per task (items of similar cost, e.g.
    chunks of candidates), with the same threads, nesting rule and ``done`` as :func:`map_rows`."""
    res = map_rows(lambda sl: [fn(x) for x in items[sl]], len(items), min_rows=1, per_thread=1 << 30,
                   done=done)
    return [y for part in res for y in part]
