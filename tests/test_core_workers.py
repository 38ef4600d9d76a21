"""The thread pool of the skeleton build (core.workers): a map is a serial loop split into parts,
in order, and a build on several threads gives exactly the arrays of a serial build."""
import threading

import numpy as np
import pytest

import core
from core import workers
from core.skeleton import build_skeleton
from oracles import cornell_box
from test_core_skeleton import mixed, tilted_boxes

CELL_ARRAYS = ("kind", "line_point", "line_dir", "segment", "blockers", "degenerate", "one_kind",
               "one_support", "one_s", "one_ends", "one_orientation", "one_blockers")


def test_map_rows_covers_the_rows_in_order_on_several_threads(monkeypatch):
    monkeypatch.setenv("VISIBILITY_SKELETON_THREADS", "3")
    seen = []

    def part(sl):
        seen.append(threading.current_thread().name)
        return np.arange(sl.start, sl.stop)

    parts = workers.map_rows(part, 10_000, min_rows=100)
    assert len(parts) == 6                                   # 2 parts per thread
    assert np.array_equal(np.concatenate(parts), np.arange(10_000))
    assert all(name.startswith("visibility-skeleton") for name in seen)


def test_map_blocks_gives_every_block_in_order(monkeypatch):
    monkeypatch.setenv("VISIBILITY_SKELETON_THREADS", "3")
    names = set()

    def block(r0, b):
        names.add(threading.current_thread().name)
        return (r0, b)

    got = workers.map_blocks(block, 10_007, 100)
    assert got == [(r0, min(100, 10_007 - r0)) for r0 in range(0, 10_007, 100)]
    assert any(n.startswith("visibility-skeleton") for n in names)
    assert workers.map_blocks(block, 0, 100) == []
    assert workers.map_blocks(block, 50, 100) == [(0, 50)]
    # parts of (rows, values) joined column by column, in order
    parts = workers.map_blocks(lambda r0, b: (np.arange(r0, r0 + b), np.full(b, r0)), 1050, 100)
    rows, firsts = workers.join_columns(parts)
    assert np.array_equal(rows, np.arange(1050)) and np.array_equal(firsts, rows // 100 * 100)
    assert workers.join_columns([], "none") == "none"


def test_map_dealt_deals_the_rows_out_in_turn_to_a_part_per_thread(monkeypatch):
    monkeypatch.setenv("VISIBILITY_SKELETON_THREADS", "3")
    parts = workers.map_dealt(lambda rows: rows, 10_000, min_rows=100)
    assert [p[:3].tolist() for p in parts] == [[0, 3, 6], [1, 4, 7], [2, 5, 8]]
    assert np.array_equal(np.sort(np.concatenate(parts)), np.arange(10_000))
    assert len(workers.map_dealt(lambda rows: rows, 250, min_rows=100)) == 2
    assert [p.tolist() for p in workers.map_dealt(lambda rows: rows, 5, min_rows=100)] == [[0, 1, 2, 3, 4]]
    inner = workers.map_rows(lambda sl: len(workers.map_dealt(lambda r: r, 10_000, min_rows=10)),
                             10_000, min_rows=10)
    assert inner == [1] * len(inner)                        # nested: serial in the worker


def test_small_maps_nested_maps_and_one_thread_run_serially(monkeypatch):
    monkeypatch.setenv("VISIBILITY_SKELETON_THREADS", "2")
    assert len(workers.map_rows(lambda sl: sl, 1000, min_rows=1024)) == 1
    inner = workers.map_rows(lambda sl: len(workers.map_rows(lambda s2: s2, 10_000, min_rows=10)),
                             10_000, min_rows=10)
    assert inner == [1] * len(inner) and len(inner) == 4
    monkeypatch.setenv("VISIBILITY_SKELETON_THREADS", "1")
    assert workers.map_rows(lambda sl: (sl.start, sl.stop), 10_000, min_rows=1) == [(0, 10_000)]


def test_errors_and_cancels_reach_the_caller(monkeypatch):
    monkeypatch.setenv("VISIBILITY_SKELETON_THREADS", "2")

    def part(sl):
        if sl.start > 0:
            raise ValueError("bad part")
        return sl

    with pytest.raises(ValueError, match="bad part"):
        workers.map_rows(part, 10_000, min_rows=10)
    ticks = []

    def done(f):
        ticks.append(f)
        if f >= 0.5:
            raise core.Cancelled("stop")

    with pytest.raises(core.Cancelled):
        workers.map_items(lambda x: x * x, list(range(10)), done=done)
    assert ticks == [0.1, 0.2, 0.3, 0.4, 0.5]
    assert workers.map_items(lambda x: x * x, list(range(10))) == [x * x for x in range(10)]


def test_openblas_runs_on_one_thread_while_parts_run_and_gets_its_threads_back(monkeypatch):
    fns = workers._openblas()
    if fns is None:
        pytest.skip("numpy's OpenBLAS is not found in this process (another BLAS)")
    set_threads, get_threads = fns
    monkeypatch.setenv("VISIBILITY_SKELETON_THREADS", "2")
    before = get_threads()
    set_threads(2)
    try:
        if get_threads() != 2:
            pytest.skip("this OpenBLAS runs on one thread only")
        inside = workers.map_rows(lambda sl: get_threads(), 10_000, min_rows=10)
        assert inside == [1] * 4
        assert get_threads() == 2
        with pytest.raises(ZeroDivisionError):                 # restored after an error, too
            workers.map_rows(lambda sl: 1 / 0, 10_000, min_rows=10)
        assert get_threads() == 2
        monkeypatch.setenv("VISIBILITY_SKELETON_THREADS", "1")  # a serial map leaves it alone
        assert workers.map_rows(lambda sl: get_threads(), 10_000, min_rows=10) == [2]
    finally:
        set_threads(before)


def test_thread_count_from_the_environment(monkeypatch):
    monkeypatch.setenv("VISIBILITY_SKELETON_THREADS", "0")
    assert workers.n_threads() == 1
    monkeypatch.setenv("VISIBILITY_SKELETON_THREADS", "two")
    with pytest.raises(ValueError, match="VISIBILITY_SKELETON_THREADS"):
        workers.n_threads()
    monkeypatch.delenv("VISIBILITY_SKELETON_THREADS")
    assert workers.n_threads() >= 1


@pytest.mark.parametrize("make", [lambda: core.Scene.from_polygons(*cornell_box(3)[:2]),
                                  lambda: tilted_boxes(6, 3), lambda: mixed(2)],
                         ids=["cornell", "boxes-6", "mixed"])
def test_threaded_build_is_the_serial_build(monkeypatch, make):
    """Every map split into many small parts on 3 threads: the same cells, bit for bit."""
    scene = make()
    monkeypatch.setenv("VISIBILITY_SKELETON_THREADS", "1")
    serial = build_skeleton(scene)
    monkeypatch.setenv("VISIBILITY_SKELETON_THREADS", "3")
    monkeypatch.setattr(workers, "_ROW_SCALE", 0.0)
    ticks = []
    threaded = build_skeleton(scene, progress=ticks.append)
    assert ticks == sorted(ticks) and ticks[-1] == 1.0
    for name in CELL_ARRAYS:
        assert np.array_equal(getattr(serial, name), getattr(threaded, name)), name
    assert [tuple(g) for g in serial.generators] == [tuple(g) for g in threaded.generators]
    assert serial.counts() == threaded.counts()
    assert serial.counts()["VE"] > 0


@pytest.mark.parametrize("threads", ["1", "2", "3"])
def test_breakpoints_sorted_by_family_ranges_on_threads_are_lexsorted(monkeypatch, threads):
    """The 1-cells' breakpoints (family, parameter, whether a 0-cell) sorted in ranges of
    families on the threads come in np.lexsort's order, ties (equal parameters, as at a
    degenerate 0-cell) included."""
    from core.one_cells import _lexsort_by_family
    monkeypatch.setenv("VISIBILITY_SKELETON_THREADS", threads)
    rng = np.random.default_rng(5)
    n, F = 1_200_000, 300_000
    fam = rng.integers(0, F, n)
    mid = rng.integers(0, 50, n) / 49.0                     # many equal parameters
    last = rng.random(n) < 0.5
    assert np.array_equal(_lexsort_by_family(last, mid, fam, F), np.lexsort((last, mid, fam)))
