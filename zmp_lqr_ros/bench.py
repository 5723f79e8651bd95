"""
Benchmark ``zmp-lqr-bench``: ZmpLqr.solve against Drake's ZmpPlanner.Plan.

Both planners get the same footstep-like piecewise-linear ZMP references
(holds on alternating feet, ramps between them, the last segment stationary) of
35, 200, 1,000 and 10,000 segments, in three modes measured in the same run:

* ``warm``: the median of many back-to-back calls (caches hot, as in a loop);
* ``cold``: every timed call is preceded by other work, as in a node that does
  other things between replans: the other planner's call, one allocation of
  ``CONSOLIDATE_BYTES`` (glibc's malloc then merges the small chunks that call
  freed: see below) and a write over ``COLD_SCRATCH_BYTES`` of memory (evicting
  the CPU's L1 and L2 caches).  Each call is timed alone; the median over the
  calls is reported;
* ``cold-heap``: the same without that allocation, so that the timed call's
  first allocation of 1 KiB or more also pays for glibc merging the chunks the
  other planner's call freed (after Drake's ``Plan`` on 1,000 segments that
  one allocation took 420-510 us on this machine, against 1 us otherwise).

The ratio ours / Drake and the time per segment are reported for each size and
mode.  Drake (the ``drake`` wheel) is imported only here, so the package does
not need it.
"""

import argparse
import sys
import time
from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np

from zmp_lqr_ros.lqr import ZmpLqr
from zmp_lqr_ros.robot.model import STANCE_WIDTH

DEFAULT_SEGMENTS = (35, 200, 1000, 10000)
MODES = ('warm', 'cold', 'cold-heap')
#: Memory written between two timed calls in the cold modes (more than this machine's
#: per-core L2 cache of 2 MiB).
COLD_SCRATCH_BYTES = 8 << 20
#: Allocated and freed after the other planner's call in the ``cold`` mode: glibc's
#: malloc merges its freed small ("fast bin") chunks on the first request of at least
#: 1 KiB, a cost of the other planner's frees that would else fall on the timed call.
CONSOLIDATE_BYTES = 8 << 10
#: The clock of every measurement (a module attribute so that a test can replace it).
clock = time.perf_counter


def footstep_reference(n_segments: int, single_support: float = 0.8,
                       double_support: float = 0.4, step_length: float = 0.25,
                       step_width: float = STANCE_WIDTH) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return (breaks, knots) of a footstep-like piecewise-linear ZMP reference.

    Segments alternate between a hold on a foot (single support) and a ramp to
    the next, alternating foot (double support); the first ramp starts at the
    midpoint between the feet and the last segment is a hold (stationary end,
    as Drake requires).  knots has shape (n_segments + 1, 2).
    """
    if n_segments < 1:
        raise ValueError('n_segments must be >= 1, got %r' % (n_segments,))
    durations = np.where(np.arange(n_segments) % 2 == 0, double_support, single_support)
    breaks = np.r_[0.0, np.cumsum(durations)]
    knots = np.zeros((n_segments + 1, 2))
    step = np.arange(1, n_segments + 1) // 2 + (np.arange(1, n_segments + 1) % 2)
    knots[1:, 0] = step * step_length
    knots[1:, 1] = np.where(step % 2 == 1, 0.5, -0.5) * step_width
    knots[-1] = knots[-2]                            # stationary last segment
    return breaks, knots


def linear_coefs(breaks: np.ndarray, knots: np.ndarray) -> np.ndarray:
    """Return (n, 2, 2) coefficients of the piecewise-linear interpolant of knots."""
    slopes = (knots[1:] - knots[:-1]) / np.diff(breaks)[:, None]
    return np.stack([knots[:-1], slopes], axis=1)


def median_time(func: Callable[[], object], repeats: int) -> float:
    """Return the median wall time of ``repeats`` calls of func (after one warm-up)."""
    func()
    times = []
    for _ in range(repeats):
        start = clock()
        func()
        times.append(clock() - start)
    return float(np.median(times))


def consolidate_heap() -> None:
    """Allocate and free ``CONSOLIDATE_BYTES``: glibc's malloc merges its freed small chunks."""
    np.empty(CONSOLIDATE_BYTES, dtype=np.uint8)


def cold_times(funcs: Sequence[Callable[[], object]], samples: int,
               scratch: np.ndarray, consolidate: bool = True) -> List[float]:
    """
    Return the median single-call time of each of funcs, caches cold.

    The calls are interleaved (funcs[0], funcs[1], funcs[0], ...), and before each
    timed call ``scratch`` is written over, so that every call starts after other
    work, like a replan in a busy node.  With ``consolidate`` one allocation of
    ``CONSOLIDATE_BYTES`` comes first (untimed), so that no call pays for merging
    the heap chunks the call before it freed.
    """
    times = [[] for _ in funcs]
    for _ in range(samples):
        for func, record in zip(funcs, times):
            if consolidate:
                consolidate_heap()
            scratch += 1.0                               # other work between calls
            start = clock()
            func()
            record.append(clock() - start)
    return [float(np.median(record)) for record in times]


def _row(n: int, mode: str, ours: float, drake: float, repeats: int, err: float) -> dict:
    """Return one table row (times in s)."""
    return dict(segments=n, mode=mode, ours=ours, drake=drake, ratio=ours / drake,
                ours_per_segment=ours / n, drake_per_segment=drake / n, repeats=repeats,
                max_com_difference=err)


def run(segments: Sequence[int] = DEFAULT_SEGMENTS, com_height: float = 1.0,
        budget: float = 1.0, rounds: int = 5, modes: Sequence[str] = MODES) -> List[dict]:
    """
    Measure ZmpLqr.solve and Drake's ZmpPlanner.Plan on the same references.

    ``budget`` seconds of repeats per planner, size and mode.  In the warm mode they
    are split into ``rounds`` interleaved rounds (ours, Drake, ours, ...) so that
    load changes hit both; in the cold modes every single call alternates.
    """
    unknown = set(modes) - set(MODES)
    if unknown or not modes:
        raise ValueError('modes must be a non-empty subset of %s, got %s' % (MODES, modes))
    try:
        from pydrake.planning import ZmpPlanner
        from pydrake.trajectories import PiecewisePolynomial
    except ImportError as err:
        raise RuntimeError('zmp-lqr-bench needs Drake for the comparison: '
                           'pip install drake (%s)' % err) from None
    Q, R, gravity = np.eye(2), 0.1 * np.eye(2), 9.81
    lqr = ZmpLqr(com_height, Q, R, gravity)
    scratch = np.zeros(COLD_SCRATCH_BYTES // 8)
    rows = []
    for n in segments:
        breaks, knots = footstep_reference(n)
        coefs = linear_coefs(breaks, knots)
        x0 = np.zeros(4)
        x0[:2] = knots[0]
        zmp_d = PiecewisePolynomial.FirstOrderHold(breaks, knots.T)
        drake = ZmpPlanner()

        def ours():
            return lqr.solve(breaks, coefs, x0)

        def theirs():
            drake.Plan(zmp_d, x0, com_height, gravity, Q, R)

        # Agreement check, so that the two timed calls solve the same problem.
        plan = ours()
        theirs()
        ts = np.linspace(breaks[0], breaks[-1], 50)
        err = max(float(np.max(np.abs(drake.get_nominal_com(t).ravel() - plan.com(t))))
                  for t in ts)
        t_ours = median_time(ours, 3)
        t_theirs = median_time(theirs, 3)
        if 'warm' in modes:
            reps_ours = max(5, int(budget / rounds / t_ours))
            reps_theirs = max(3, int(budget / rounds / t_theirs))
            ours_t, theirs_t = [], []
            for _ in range(rounds):
                ours_t.append(median_time(ours, reps_ours))
                theirs_t.append(median_time(theirs, reps_theirs))
            rows.append(_row(n, 'warm', float(np.median(ours_t)), float(np.median(theirs_t)),
                             rounds * reps_ours, err))
        for mode in ('cold', 'cold-heap'):
            if mode not in modes:
                continue
            # The scratch write costs about as much as Drake's call: count it in the budget.
            samples = max(11, int(budget / (t_ours + 2 * t_theirs)))
            cold_ours, cold_theirs = cold_times((ours, theirs), samples, scratch,
                                                consolidate=mode == 'cold')
            rows.append(_row(n, mode, cold_ours, cold_theirs, samples, err))
    return rows


def format_table(rows: List[dict], markdown: bool = False) -> str:
    """Format the benchmark rows as plain text or as a markdown table."""
    head = ['segments', 'mode', 'ZmpLqr.solve', 'Drake Plan', 'ratio', 'ours / segment',
            'ours marginal / segment', 'Drake / segment', 'max COM difference']
    body = []
    previous = {}
    for row in rows:
        # Marginal cost: time added per extra segment since the previous (smaller) size.
        marginal = '-'
        before = previous.get(row['mode'])
        if before is not None and row['segments'] > before['segments']:
            marginal = '%.2f us' % ((row['ours'] - before['ours'])
                                    / (row['segments'] - before['segments']) * 1e6)
        previous[row['mode']] = row
        body.append([
            '%d' % row['segments'],
            row['mode'],
            '%.1f us' % (row['ours'] * 1e6),
            '%.1f us' % (row['drake'] * 1e6),
            '%.3f' % row['ratio'],
            '%.2f us' % (row['ours_per_segment'] * 1e6),
            marginal,
            '%.2f us' % (row['drake_per_segment'] * 1e6),
            '%.1e m' % row['max_com_difference'],
        ])
    if markdown:
        lines = ['| ' + ' | '.join(head) + ' |', '|' + '|'.join(['---:'] * len(head)) + '|']
        lines += ['| ' + ' | '.join(cells) + ' |' for cells in body]
        return '\n'.join(lines)
    widths = [max(len(h), *(len(cells[i]) for cells in body)) for i, h in enumerate(head)]
    fmt = '  '.join('%%%ds' % w for w in widths)
    return '\n'.join([fmt % tuple(head)] + [fmt % tuple(cells) for cells in body])


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of the ``zmp-lqr-bench`` console script."""
    parser = argparse.ArgumentParser(
        description='Median solve time of ZmpLqr.solve vs Drake ZmpPlanner.Plan on '
                    'footstep-like piecewise-linear ZMP references, warm and cold.')
    parser.add_argument('--segments', type=int, nargs='+', default=list(DEFAULT_SEGMENTS),
                        help='reference sizes (default: %(default)s)')
    parser.add_argument('--budget', type=float, default=1.0,
                        help='seconds of repeats per planner and size (default: %(default)s)')
    parser.add_argument('--height', type=float, default=1.0,
                        help='COM height in m (default: %(default)s)')
    parser.add_argument('--modes', nargs='+', choices=MODES, default=list(MODES),
                        help='warm: back-to-back calls; cold: other work between calls; '
                             'cold-heap: also glibc merging the other call\'s freed heap '
                             'chunks (default: %(default)s)')
    parser.add_argument('--markdown', action='store_true', help='print a markdown table')
    args = parser.parse_args(argv)
    try:
        rows = run(args.segments, com_height=args.height, budget=args.budget,
                   modes=args.modes)
    except RuntimeError as err:
        print(err, file=sys.stderr)
        return 1
    print(format_table(rows, markdown=args.markdown))
    return 0


if __name__ == '__main__':
    sys.exit(main())
