"""
The numbers of ``zmp-lqr-node-bench``: replan latency statistics and the printed report.

Pure (no ROS): :func:`latency_statistics` turns part 1's measured replans
(seconds per part, keys :data:`KEYS`) and Drake's interleaved ``Plan()``
times into medians, percentiles and ratios (ms); :func:`latency_report` and
:func:`storm_report` write part 1's and part 2's results as the lines the
command prints.
"""

from typing import Dict, List, Sequence

import numpy as np

PARTS = ('spline', 'solve', 'sample', 'message', 'publish')
KEYS = PARTS + ('other', 'total')  # other: decode, contact detection, callback overhead


def latency_statistics(samples: Sequence[Dict[str, float]], touchdowns: Sequence[bool],
                       points: Sequence[int], paths: Sequence[float],
                       drake_times: Sequence[float], drake_error: float,
                       sample_period: float, solved: int) -> Dict[str, object]:
    """
    Return part 1's per-component medians (ms), Drake's Plan() times and the ratios.

    ``samples``: one dict of part times (s, keys :data:`KEYS`) per contact
    change, ``touchdowns`` whether it was a touchdown, ``points`` its sample
    count, ``paths`` the time to publish its paths (s); ``drake_times`` the
    interleaved Drake Plan() times (s), ``drake_error`` its COM difference to
    ZmpLqr (m); ``solved`` the replans that solved their reference.
    """
    out = {'contact_changes': len(samples), 'points_median': float(np.median(points)),
           'points_max': int(max(points)), 'sample_period': sample_period,
           'solved_replans': solved}
    for key in KEYS:
        vals = np.array([s[key] for s in samples]) * 1e3
        out['%s_ms_median' % key] = float(np.median(vals))
    tot = np.array([s['total'] for s in samples]) * 1e3
    landed = np.array(touchdowns)
    for key in KEYS:  # touchdowns move a placement (a new reference); lift-offs do not
        vals = np.array([s[key] for s in samples]) * 1e3
        out['%s_ms_median_touchdown' % key] = float(np.median(vals[landed]))
        out['%s_ms_median_liftoff' % key] = float(np.median(vals[~landed]))
    out['total_ms_p90'] = float(np.percentile(tot, 90))
    out['total_ms_p99'] = float(np.percentile(tot, 99))
    out['total_ms_max'] = float(tot.max())
    out['paths_ms_median'] = float(np.median(paths) * 1e3)
    dr = np.array(drake_times) * 1e3
    out['drake_plan_ms_median'] = float(np.median(dr))
    out['drake_plan_ms_p99'] = float(np.percentile(dr, 99))
    out['drake_com_difference_m'] = drake_error
    out['ratio_median'] = out['total_ms_median'] / out['drake_plan_ms_median']
    out['ratio_p99'] = out['total_ms_p99'] / out['drake_plan_ms_median']
    return out


def latency_report(lat: Dict[str, object]) -> List[str]:
    """Return the printed lines of part 1's results (:func:`latency_statistics`)."""
    lines = [
        'Replan latency, contact change received -> com_reference + lqr_gains published',
        '(16-footstep paper plan, sample_period %g s, %d contact changes, %.0f points '
        'median, %d max; %d of them solved, the others restarted)'
        % (lat['sample_period'], lat['contact_changes'], lat['points_median'],
           lat['points_max'], lat['solved_replans']),
        '  %-8s %8s %10s %10s' % ('part', 'median', 'touchdown', 'lift-off')]
    for key in KEYS:
        lines.append('  %-8s %6.3f ms %7.3f ms %7.3f ms'
                     % (key, lat['%s_ms_median' % key], lat['%s_ms_median_touchdown' % key],
                        lat['%s_ms_median_liftoff' % key]))
    lines += [
        '  total p90 %.3f ms, p99 %.3f ms, max %.3f ms'
        % (lat['total_ms_p90'], lat['total_ms_p99'], lat['total_ms_max']),
        '  (after the total: paths %.3f ms median)' % lat['paths_ms_median'],
        "Drake ZmpPlanner.Plan() on the whole paper plan, interleaved: median %.3f ms, "
        "p99 %.3f ms (COM vs ZmpLqr within %.1e m)"
        % (lat['drake_plan_ms_median'], lat['drake_plan_ms_p99'],
           lat['drake_com_difference_m']),
        '  node replan / Drake Plan(): median %.2fx (goal <= 1.0), p99 %.2fx of '
        "Drake's median (goal <= 3)" % (lat['ratio_median'], lat['ratio_p99'])]
    return lines


def storm_report(sus: Dict[str, object]) -> List[str]:
    """Return the printed lines of part 2's results (the contact-change storm)."""
    return [
        'Storm: %(sent)d contact changes sent at %(rate_hz).0f/s (%(sim_seconds).2f s '
        'simulated), %(received)d wrenches received (sensor QoS keeps the latest), '
        '%(contact_changes)d changes committed' % sus,
        '  %(replans)d replans (%(replans_per_sim_s).1f per simulated s; bound '
        '%(replan_bound)d for min_replan_interval %(min_replan_interval)g s), '
        '%(coalesced_replans)d of them coalesced, %(deferred_replans)d deferred' % sus,
        '  final contact state: left in contact = %s (expected False), last replan: '
        '%r -> %s' % (sus['final_contact_left'], sus['final_replan_cause'],
                      'correct' if sus['final_contact_state_ok'] else 'WRONG'),
        '  send->callback lag median: first second %.2f ms, last second %.2f ms; '
        'max %.2f ms' % (sus['lag_ms_median_first_second'],
                         sus['lag_ms_median_last_second'], sus['lag_ms_max'])]
