"""Where the backward pass keeps every stage's cost-to-go and level set for the forward pass.

All stages in memory when they fit in the budget (:class:`_StoredTables`), else checkpoints
and a recomputation segment by segment (:class:`_SegmentedTables`); the numba thread settings
of the pass and the loop over stages (with the model of the next stage on a worker thread).
"""

from __future__ import annotations

import abc
import os

import numpy as np

from ems.dp.stages import PARALLEL_MIN_EVALUATIONS

#: Memory the stored cost-to-go and level-set tables may take before :func:`solve` switches to
#: recomputing them segment by segment (bytes): 384 MiB, so that with the process's own
#: ~170-200 MB a DP stays within 600 MB (issue 10). The BEVx on the UDDS (2978 SOC nodes x 10
#: speeds, 1369 steps) needs 326 MB and fits; an hour-long trip (3700 x 10 x 3613) needs
#: about 1 GiB and is recomputed in three segments (the same solution, about twice the work).
DEFAULT_TABLE_BUDGET_BYTES = 384 * 2**20


class _TableLayout:
    """Shape of one stage's table as stored (the kernel layout for numba, else grid order)
    and how to view it in grid order."""

    def __init__(self, shape: tuple[int, ...], sweep: int | None):
        self.shape = tuple(shape)
        self.sweep = sweep
        self.size = int(np.prod(shape))

    def grid_view(self, table: np.ndarray) -> np.ndarray:
        return table if self.sweep is None else np.moveaxis(table, -1, self.sweep)


class _Tables(abc.ABC):
    """Every stage's float32 cost-to-go and level set for the forward pass: ``flat(k)`` (in the
    stored layout) and ``grid(k)`` (in grid order) give ``(J_k, L_k)``."""

    layout: _TableLayout
    segments = 1

    @abc.abstractmethod
    def flat(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``(J_k, L_k)`` as flat float32 arrays in the stored layout."""

    def grid(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        J, L = self.flat(k)
        return (
            self.layout.grid_view(J.reshape(self.layout.shape)),
            self.layout.grid_view(L.reshape(self.layout.shape)),
        )


class _StoredTables(_Tables):
    """All stages in memory."""

    def __init__(self, layout: _TableLayout, n_steps: int, final_L: np.ndarray):
        self.layout = layout
        self.data = np.empty((2, n_steps + 1, layout.size), dtype=np.float32)
        self.data[0, n_steps] = 0.0
        self.data[1, n_steps] = final_L

    def rows(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Where stage ``k`` writes its tables."""
        return self.data[0, k], self.data[1, k]

    def flat(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        return self.data[0, k], self.data[1, k]


class _SegmentedTables(_Tables):
    """The tables of ``segment + 1`` stages at a time, for problems whose tables exceed the
    budget.

    The first backward pass keeps only checkpoints: the stage state (float64 level set and
    extended cost-to-go) and tables every ``segment`` stages. A segment's tables are then
    recomputed from the checkpoint at its end when the forward pass (which runs forward, so
    each segment once) asks for them. The recomputed stages are the same computation from the
    same state, so the solution is identical to the all-in-memory one, at twice the model
    and kernel work.
    """

    def __init__(self, layout, n_steps, final_L, segment, stages, overlap):
        self.layout = layout
        self.n_steps = n_steps
        self.segment = int(segment)
        self.stages = stages
        self.overlap = overlap
        self.data = np.empty((2, self.segment + 1, layout.size), dtype=np.float32)
        self.scratch = np.empty((2, layout.size), dtype=np.float32)
        final = (np.zeros(layout.size, np.float32), np.asarray(final_L, np.float32))
        self.checkpoints = {n_steps: (stages.state(), final)}
        self.segments = -(-n_steps // self.segment)
        self.lo = self.hi = None

    def first_pass(self, steps) -> None:
        def rows(k):
            return self.scratch[0], self.scratch[1]

        def after(k):
            if k % self.segment == 0:
                self.checkpoints[k] = (
                    self.stages.state(),
                    (self.scratch[0].copy(), self.scratch[1].copy()),
                )

        _run_stages(self.stages, steps, rows, self.overlap, after)

    def _load(self, k: int) -> None:
        m = min(k // self.segment, self.segments - 1)
        lo, hi = m * self.segment, min((m + 1) * self.segment, self.n_steps)
        state, (J_hi, L_hi) = self.checkpoints[hi]
        self.stages.restore(state)
        self.data[0, hi - lo], self.data[1, hi - lo] = J_hi, L_hi

        def rows(j):
            return self.data[0, j - lo], self.data[1, j - lo]

        _run_stages(self.stages, range(hi - 1, lo - 1, -1), rows, self.overlap)
        self.lo, self.hi = lo, hi

    def flat(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        if self.lo is None or not self.lo <= k <= self.hi:
            self._load(k)
        return self.data[0, k - self.lo], self.data[1, k - self.lo]


class _KernelThreads:
    """numba settings for the backward passes: stages below ``PARALLEL_MIN_EVALUATIONS`` run
    their kernel on one thread; work items are handed out one at a time (a thread slowed down
    by other load on the machine takes fewer of them). Yields whether the kernels run on one
    thread."""

    def __init__(self, stages, backend: str):
        self.numba = backend == "numba"
        self.single = (
            stages.size * stages.problem.n_controls < PARALLEL_MIN_EVALUATIONS
            if self.numba
            else True
        )

    def __enter__(self) -> bool:
        if self.numba:
            import numba

            self.threads = numba.get_num_threads()
            if self.single:
                numba.set_num_threads(1)
            self.chunksize = numba.set_parallel_chunksize(1)
        return self.single

    def __exit__(self, *exc) -> None:
        if self.numba:
            import numba

            numba.set_num_threads(self.threads)
            numba.set_parallel_chunksize(self.chunksize)


def _run_stages(stages, steps, rows, overlap: bool, after=None) -> None:
    """Run the backward stages ``steps`` (in that order), stage ``k`` writing its float32
    tables into ``rows(k)``; ``after(k)`` is called once stage ``k`` is done.

    With ``overlap`` the model of each stage is evaluated on a worker thread while the kernel
    of the previous one runs here (both release the GIL in their compiled parts).

    The backward pass over :class:`_StoredTables` (``rows`` is its ``rows``) is checkpointed
    on disk when the command asked for it (:mod:`ems.dp.checkpoint`): the stages already done
    are skipped and the tables live in the checkpoint's memory map."""
    disk = None
    if after is None and isinstance(getattr(rows, "__self__", None), _StoredTables):
        from ems.dp.checkpoint import active

        disk = active()
        if disk is not None:
            steps, after = disk.attach(rows.__self__, stages, steps)
            if after is None:  # the file holds another solve in progress
                disk = None
    _run_stage_loop(stages, steps, rows, overlap, after)
    if disk is not None:
        disk.finish()


def _run_stage_loop(stages, steps, rows, overlap: bool, after) -> None:
    if not overlap:
        for k in steps:
            stages.run(k, stages.prepare(k), *rows(k))
            if after is not None:
                after(k)
        return
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="dp-model") as pool:
        pending, current = None, None
        for k in steps:
            submitted = pool.submit(stages.prepare, k)
            if pending is not None:
                stages.run(current, pending.result(), *rows(current))
                if after is not None:
                    after(current)
            pending, current = submitted, k
        if pending is not None:
            stages.run(current, pending.result(), *rows(current))
            if after is not None:
                after(current)


def _usable_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


__all__ = ["DEFAULT_TABLE_BUDGET_BYTES"]
