"""
The benchmark zmp-lqr-bench: its reference, its measurement logic and its table.

No speed is asserted (the machine's load is unknown).  The measurement logic is
checked with an injected clock: each planner call advances it by a known
duration (ours 100 us, Drake 400 us), so the bench must report exactly those, in
every mode; a bench that swapped the planners, timed the wrong call, or (in
cold_times) timed the other work between calls would report other numbers.
"""

import re
import sys

import numpy as np
import pytest

import zmp_lqr_ros.bench as bench
from zmp_lqr_ros.bench import footstep_reference, format_table, linear_coefs, main, run
from zmp_lqr_ros.lqr import ZmpLqr

OURS_DURATION, DRAKE_DURATION = 1e-4, 4e-4


class FakeClock:
    """A clock that only the planners' calls advance."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_bench_reference():
    """The footstep-like reference: knot positions and durations from their definition."""
    breaks, knots = footstep_reference(7, single_support=0.8, double_support=0.4,
                                       step_length=0.25, step_width=0.26)
    assert np.allclose(np.diff(breaks), [0.4, 0.8, 0.4, 0.8, 0.4, 0.8, 0.4])
    # Ramp to the first foot, hold, ramp to the next (alternating sides), ..., hold.
    want = [[0, 0], [0.25, 0.13], [0.25, 0.13], [0.5, -0.13], [0.5, -0.13], [0.75, 0.13],
            [0.75, 0.13], [0.75, 0.13]]
    assert np.allclose(knots, want)
    coefs = linear_coefs(breaks, knots)
    assert coefs.shape == (7, 2, 2)
    # The linear coefficients interpolate the knots: value at each segment end.
    assert np.allclose(coefs[:, 0] + coefs[:, 1] * np.diff(breaks)[:, None], knots[1:])
    plan = ZmpLqr(1.0, np.eye(2), 0.1 * np.eye(2)).solve(breaks, coefs, np.r_[knots[0], 0, 0])
    assert np.allclose(plan.zmp(breaks[:-1] + 0.1), knots[:-1] + 0.1 * coefs[:, 1])
    with pytest.raises(ValueError, match='n_segments'):
        footstep_reference(0)


def test_table_layout():
    row = dict(segments=35, mode='cold', ours=1e-4, drake=4e-4, ratio=0.25,
               ours_per_segment=1e-4 / 35, drake_per_segment=4e-4 / 35, max_com_difference=1e-15)
    row2 = dict(row, segments=135, ours=2e-4)
    table = format_table([row, row2], markdown=True).splitlines()
    assert table[0].startswith('| segments | mode | ZmpLqr.solve | Drake Plan | ratio |')
    assert table[2].startswith('| 35 | cold | 100.0 us | 400.0 us | 0.250 | 2.86 us | - |')
    assert '| 1.00 us |' in table[3]        # marginal: 100 us more for 100 more segments
    assert len(table) == 4 and all(line.count('|') == 10 for line in table)
    # The marginal cost is per mode: a warm row after a cold one has none.
    table = format_table([row, dict(row2, mode='warm')]).splitlines()
    assert len(table) == 3 and re.split(r'\s{2,}', table[2].strip())[6] == '-'


@pytest.mark.parametrize('modes', [('warm', 'cold', 'cold-heap'), ('cold',)])
def test_run_reports_the_measured_durations(monkeypatch, modes):
    """The injected durations come back exactly, per size and mode, ratio 0.25."""
    planning = pytest.importorskip('pydrake.planning')
    clock = FakeClock()
    monkeypatch.setattr(bench, 'clock', clock)

    class TimedLqr(ZmpLqr):
        def solve(self, *args, **kwargs):
            clock.now += OURS_DURATION
            return super().solve(*args, **kwargs)
    real_planner = planning.ZmpPlanner

    class TimedPlanner:
        def __init__(self):
            self._planner = real_planner()

        def Plan(self, *args):
            clock.now += DRAKE_DURATION
            return self._planner.Plan(*args)

        def get_nominal_com(self, t):
            return self._planner.get_nominal_com(t)
    monkeypatch.setattr(bench, 'ZmpLqr', TimedLqr)
    monkeypatch.setattr(planning, 'ZmpPlanner', TimedPlanner)
    rows = run([3, 12], budget=0.02, rounds=2, modes=modes)
    assert [(row['segments'], row['mode']) for row in rows] == [
        (n, mode) for n in (3, 12) for mode in modes]
    for row in rows:
        assert row['ours'] == pytest.approx(OURS_DURATION, rel=1e-9)
        assert row['drake'] == pytest.approx(DRAKE_DURATION, rel=1e-9)
        assert row['ratio'] == pytest.approx(0.25, rel=1e-9)
        assert row['ours_per_segment'] == pytest.approx(OURS_DURATION / row['segments'])
        assert row['max_com_difference'] < 1e-12     # the same plan (real planners), to rounding
        assert row['repeats'] >= 10
    with pytest.raises(ValueError, match='modes'):
        run([3], modes=('hot',))


def test_cold_times_interleave_and_exclude_the_scratch_work(monkeypatch):
    """Each call is timed alone, after the (untimed) scratch write; calls alternate."""
    clock = FakeClock()
    monkeypatch.setattr(bench, 'clock', clock)
    order = []

    def call(name, duration):
        def func():
            order.append(name)
            clock.now += duration
        return func

    class Scratch:
        """Other work that takes 1 s on the injected clock: it must not be timed."""

        def __iadd__(self, value):
            order.append('scratch')
            clock.now += 1.0
            return self

    def consolidate():
        order.append('consolidate')
        clock.now += 1.0
    monkeypatch.setattr(bench, 'consolidate_heap', consolidate)
    medians = bench.cold_times((call('a', 2e-4), call('b', 5e-4)), 5, Scratch())
    assert medians == pytest.approx([2e-4, 5e-4], rel=1e-9)
    assert order == ['consolidate', 'scratch', 'a', 'consolidate', 'scratch', 'b'] * 5
    # cold-heap: the same without the consolidating allocation
    order.clear()
    medians = bench.cold_times((call('a', 2e-4), call('b', 5e-4)), 3, Scratch(),
                               consolidate=False)
    assert medians == pytest.approx([2e-4, 5e-4], rel=1e-9)
    assert order == ['scratch', 'a', 'scratch', 'b'] * 3


def test_console_script_prints_every_mode(capsys):
    pytest.importorskip('pydrake.planning')
    assert main(['--segments', '4', '9', '--budget', '0.02', '--markdown']) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 8 and lines[0].startswith('| segments | mode | ZmpLqr.solve |')
    cells = [[c.strip() for c in line.strip('|').split('|')] for line in lines[2:]]
    assert [(c[0], c[1]) for c in cells] == [(n, mode) for n in ('4', '9')
                                             for mode in ('warm', 'cold', 'cold-heap')]
    for c in cells:
        ours, drake, ratio = float(c[2].split()[0]), float(c[3].split()[0]), float(c[4])
        assert ratio == pytest.approx(ours / drake, rel=0.02, abs=2e-3)
        assert float(c[8].split()[0]) < 1e-12           # max COM difference


def test_console_script_without_drake(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, 'pydrake.planning', None)     # import fails
    assert main(['--segments', '4']) == 1
    assert 'pip install drake' in capsys.readouterr().err
