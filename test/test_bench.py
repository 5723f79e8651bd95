"""
The benchmark zmp-lqr-bench: its reference, its table and a tiny real run.

No timing is asserted (the machine's load is unknown); only that the run
measures both planners on the same problem and reports it consistently.
"""

import sys

import numpy as np
import pytest

from zmp_lqr_ros.bench import footstep_reference, format_table, linear_coefs, main, run
from zmp_lqr_ros.lqr import ZmpLqr


@pytest.fixture(scope='module')
def lqr():
    return ZmpLqr(1.0, np.eye(2), 0.1 * np.eye(2))


def test_bench_reference_and_table(lqr):
    """The benchmark's footstep-like reference: holds and ramps, stationary end."""
    breaks, knots = footstep_reference(35)
    coefs = linear_coefs(breaks, knots)
    assert breaks.shape == (36,) and coefs.shape == (35, 2, 2)
    assert np.all(np.diff(breaks) > 0) and np.allclose(coefs[-1, 1], 0)
    assert np.allclose(coefs[1::2, 1], 0)          # single support: holds
    assert len(np.unique(np.sign(knots[1:-1, 1]))) == 2   # alternating feet
    plan = lqr.solve(breaks, coefs, np.r_[knots[0], 0, 0])
    assert np.allclose(plan.zmp(breaks[:-1]), knots[:-1])
    row = dict(segments=35, ours=1e-4, drake=4e-4, ratio=0.25, ours_per_segment=3e-6,
               drake_per_segment=1.2e-5, max_com_difference=1e-15)
    row2 = dict(row, segments=135, ours=2e-4)
    table = format_table([row, row2], markdown=True).splitlines()
    assert len(table) == 4 and table[2].startswith('| 35 | 100.0 us | 400.0 us | 0.250 |')
    assert all(line.count('|') == 9 for line in table)
    assert '| 1.00 us |' in table[3]            # marginal: 100 us more for 100 segments
    assert len(format_table([row, row2]).splitlines()) == 3
    with pytest.raises(ValueError, match='n_segments'):
        footstep_reference(0)


def test_run_measures_both_planners_on_the_same_problem():
    pytest.importorskip('pydrake.planning')
    rows = run([3, 12], budget=0.02, rounds=2)
    assert [row['segments'] for row in rows] == [3, 12]
    for row in rows:
        assert row['ours'] > 0 and row['drake'] > 0
        assert row['ratio'] == pytest.approx(row['ours'] / row['drake'])
        assert row['ours_per_segment'] == pytest.approx(row['ours'] / row['segments'])
        assert row['drake_per_segment'] == pytest.approx(row['drake'] / row['segments'])
        assert row['max_com_difference'] < 1e-12          # the same plan, to rounding
        assert row['repeats'] >= 10


def test_console_script_prints_the_table(capsys):
    pytest.importorskip('pydrake.planning')
    assert main(['--segments', '4', '9', '--budget', '0.02', '--markdown']) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 4 and lines[0].startswith('| segments | ZmpLqr.solve | Drake Plan |')
    assert lines[2].startswith('| 4 | ') and lines[3].startswith('| 9 | ')


def test_console_script_without_drake(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, 'pydrake.planning', None)     # import fails
    assert main(['--segments', '4']) == 1
    assert 'pip install drake' in capsys.readouterr().err
