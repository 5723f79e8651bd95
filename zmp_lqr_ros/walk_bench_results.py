"""
Results of the walking benchmark: run records, their table, the push threshold search.

Pure Python (no ROS): ``make_record`` keeps a run's headline numbers from the
demo's summary, ``aggregate`` groups the records per (plan, controller, push,
K1 scale) and ``results_table`` / ``plan_table`` / ``push_table`` write them
as markdown; ``search_push_threshold`` finds the largest survived push from
any attempt function (the benchmark's is one demo run).
"""

from dataclasses import dataclass, field
import statistics
from typing import Callable, Dict, List, Optional, Sequence, Tuple

# summary.json keys a run record keeps
RECORD_KEYS = ('plan', 'completed', 'fell', 'fall_time_s', 'steps_completed', 'steps_planned',
               'final_position_error_m', 'final_com_error_m', 'foot_placement_error_max_m',
               'qp_failures', 'real_time_factor', 'replan_time_ms_median',
               'controller_tick_ms_median', 'qp_solve_ms_median', 'loop_cpu_per_sim_second',
               'sensing', 'sensor_seed', 'lockstep')
GROUP_KEYS = ('plan', 'controller', 'push_newtons', 'feedback_gain_scale')


def make_record(summary: dict, controller: str, push: float, feedback_gain_scale: float,
                error: Optional[str] = None, **extra) -> dict:
    """One run's row: the summary's headline keys plus what the run was asked to do."""
    record = {key: summary.get(key) for key in RECORD_KEYS}
    record.update(controller=summary.get('controller') or controller, push_newtons=push,
                  feedback_gain_scale=feedback_gain_scale,
                  error=error if error is not None else summary.get('error'))
    record['completed'] = bool(record['completed']) and record['error'] is None
    record['fell_before_push'] = fell_before_push(summary, push)
    record.update(extra)
    return record


def fell_before_push(summary: dict, push: float) -> bool:
    """Tell whether a pushed walk fell before its push began (so the fall says nothing of it)."""
    if not (push and summary.get('fell')):
        return False
    try:
        start = float(summary.get('bridge_diagnostics', {}).get('push_start_s'))
        fall = float(summary.get('fall_time_s'))
    except (TypeError, ValueError):
        return False
    return not start <= fall      # no push start (nan): the push never came


# ----------------------------------------------------------------------------- tables

def fmt(value: Optional[float], scale: float = 1.0, digits: int = 1) -> str:
    """Format scale * value with digits decimals; '-' for None."""
    return '-' if value is None else f'{scale * value:.{digits}f}'


def _span(values: Sequence[float], digits: int = 2) -> str:
    if not values:
        return '-'
    lo, hi = min(values), max(values)
    return f'{lo:.{digits}f}' if f'{lo:.{digits}f}' == f'{hi:.{digits}f}' \
        else f'{lo:.{digits}f}-{hi:.{digits}f}'


def _known(records: Sequence[dict], key: str) -> List[float]:
    return [float(r[key]) for r in records if r.get(key) is not None]


def aggregate(records: Sequence[dict]) -> List[dict]:
    """
    One row per (plan, controller, push, feedback scale), in the order first seen.

    Worst case over the runs for the errors (a fall shows as a large final
    error), sums for the failures, spans for the real-time factor, the median
    of the runs' medians for the replan time.
    """
    groups: Dict[Tuple, List[dict]] = {}
    for record in records:
        groups.setdefault(tuple(record.get(k) for k in GROUP_KEYS), []).append(record)
    rows = []
    for key, runs in groups.items():
        steps = [(r['steps_completed'], r['steps_planned']) for r in runs
                 if r.get('steps_planned') is not None]
        failures = _known(runs, 'qp_failures')
        replan = _known(runs, 'replan_time_ms_median')
        tick = _known(runs, 'controller_tick_ms_median')
        loop_cpu = _known(runs, 'loop_cpu_per_sim_second')
        rows.append({
            **dict(zip(GROUP_KEYS, key)),
            'runs': len(runs), 'completed': sum(bool(r['completed']) for r in runs),
            'fell': sum(bool(r.get('fell')) for r in runs),
            'errors': [r['error'] for r in runs if r.get('error')],
            'steps_completed_min': min((s[0] or 0 for s in steps), default=None),
            'steps_completed_max': max((s[0] or 0 for s in steps), default=None),
            'steps_planned': max((s[1] for s in steps), default=None),
            'final_position_error_max_m': max(_known(runs, 'final_position_error_m'),
                                              default=None),
            'completed_final_error_max_m': max(_known([r for r in runs if r['completed']],
                                                      'final_position_error_m'), default=None),
            'final_com_error_max_m': max(_known(runs, 'final_com_error_m'), default=None),
            'foot_placement_error_max_m': max(_known(runs, 'foot_placement_error_max_m'),
                                              default=None),
            'qp_failures': int(sum(failures)) if failures else None,
            'real_time_factor': _known(runs, 'real_time_factor'),
            'replan_time_ms_median': statistics.median(replan) if replan else None,
            'controller_tick_ms_median': statistics.median(tick) if tick else None,
            'loop_cpu_per_sim_second': loop_cpu,
        })
    return rows


def plan_table(rows: Sequence[dict]) -> str:
    """Markdown table of what each plan asks (``walk_bench_plans.plan_row``)."""
    lines = ['| plan | steps | single / double support (s) | forward max (m) | '
             'sideways max (m) | turn max (deg) | turns while walking |',
             '|---|---|---|---|---|---|---|']
    for r in rows:
        lines.append(f"| {r['plan']} | {r['steps']} | {r['single_support_s']:.2f} / "
                     f"{r['double_support_s']:.2f} | {r['forward_max_m']:.3f} | "
                     f"{r['sideways_max_m']:.3f} | {r['turn_max_deg']:.1f} | "
                     f"{'yes' if r['turns_while_walking'] else 'no'} |")
    return '\n'.join(lines)


def results_table(rows: Sequence[dict]) -> str:
    """Markdown table of ``aggregate`` rows."""
    lines = ['| plan | controller | push (N) | K1 scale | completed | steps | '
             'final error pelvis / COM, worst (cm) | placement max (mm) | QP failures | '
             'real-time factor | bridge CPU s per sim s | replan median (ms) | '
             'tick median (ms) |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        if r['steps_planned'] is None:
            steps = '-'
        elif r['steps_completed_min'] == r['steps_completed_max']:
            steps = f"{r['steps_completed_min']}/{r['steps_planned']}"
        else:
            steps = f"{r['steps_completed_min']}-{r['steps_completed_max']}/{r['steps_planned']}"
        done = f"{r['completed']}/{r['runs']}" + (f" ({r['fell']} fell)" if r['fell'] else '') \
            + (f" ({len(r['errors'])} run errors)" if r['errors'] else '')
        lines.append(
            f"| {r['plan'] or '-'} | {r['controller']} | {fmt(r['push_newtons'], digits=0)} | "
            f"{fmt(r['feedback_gain_scale'], digits=1)} | {done} | {steps} | "
            f"{fmt(r['final_position_error_max_m'], 100)} / "
            f"{fmt(r['final_com_error_max_m'], 100)} | "
            f"{fmt(r['foot_placement_error_max_m'], 1000)} | "
            f"{'-' if r['qp_failures'] is None else r['qp_failures']} | "
            f"{_span(r['real_time_factor'])} | {_span(r['loop_cpu_per_sim_second'])} | "
            f"{fmt(r['replan_time_ms_median'], digits=2)} | "
            f"{fmt(r['controller_tick_ms_median'], digits=2)} |")
    return '\n'.join(lines)


def controller_totals(rows: Sequence[dict]) -> List[dict]:
    """Sum ``aggregate`` rows per controller: plans and runs completed, worst errors, spans."""
    totals: Dict[str, dict] = {}
    for r in rows:
        t = totals.setdefault(r['controller'], {
            'controller': r['controller'], 'plans': 0, 'plans_completed': 0, 'runs': 0,
            'completed': 0, 'fell': 0, 'final_position_error_max_m': None,
            'qp_failures': None, 'real_time_factor': [], 'loop_cpu_per_sim_second': [],
            'tick_ms_medians': []})
        t['plans'] += 1
        t['plans_completed'] += int(r['completed'] == r['runs'])
        for key in ('runs', 'completed', 'fell'):
            t[key] += r[key]
        if r['completed_final_error_max_m'] is not None:
            t['final_position_error_max_m'] = max(t['final_position_error_max_m'] or 0.0,
                                                  r['completed_final_error_max_m'])
        if r['qp_failures'] is not None:
            t['qp_failures'] = (t['qp_failures'] or 0) + r['qp_failures']
        t['real_time_factor'] += r['real_time_factor']
        t['loop_cpu_per_sim_second'] += r['loop_cpu_per_sim_second']
        if r['controller_tick_ms_median'] is not None:
            t['tick_ms_medians'].append(r['controller_tick_ms_median'])
    return list(totals.values())


def totals_table(totals: Sequence[dict]) -> str:
    """Markdown table of ``controller_totals``."""
    lines = ['| controller | plans completed in every run | runs completed | fell | '
             'worst final pelvis error of the completed runs (cm) | QP failures | '
             'real-time factor | bridge CPU s per sim s | tick median (ms) |',
             '|---|---|---|---|---|---|---|---|---|']
    for t in totals:
        lines.append(f"| {t['controller']} | {t['plans_completed']}/{t['plans']} | "
                     f"{t['completed']}/{t['runs']} | {t['fell']} | "
                     f"{fmt(t['final_position_error_max_m'], 100)} | "
                     f"{'-' if t['qp_failures'] is None else t['qp_failures']} | "
                     f"{_span(t['real_time_factor'])} | {_span(t['loop_cpu_per_sim_second'])} | "
                     f"{_span(t['tick_ms_medians'])} |")
    return '\n'.join(lines)


# ----------------------------------------------------------------------------- push search

@dataclass
class PushSearch:
    """A push search's outcome: the threshold, the first fall above it and every trial."""

    survived: Optional[float] = None    # largest force survived in every run at it
    fell: Optional[float] = None        # smallest force a run fell at
    trials: List[Tuple[float, bool]] = field(default_factory=list)
    confirmed: bool = False             # survived `confirm` runs, fell one resolution above

    def runs_at(self, force: float) -> List[bool]:
        """Outcomes (True = survived) of the trials at ``force``."""
        return [ok for f, ok in self.trials if f == force]


def search_push_threshold(attempt: Callable[[float], bool], start: float, step: float = 50.0,
                          resolution: float = 50.0, confirm: int = 3,
                          max_force: float = 3000.0, max_trials: int = 10) -> PushSearch:
    """
    Find the largest force (a multiple of ``resolution``) that ``attempt`` survives every time.

    From ``start``: up (survived) or down (fell) by ``step``, doubling, until the
    outcome changes; bisection to ``resolution``; then the threshold again until
    it has ``confirm`` runs, all survived (a fall there makes it the first fall
    and the threshold moves one resolution down). Stops after ``max_trials``
    attempts (then ``confirmed`` is False). Outcomes are assumed monotone in the
    force, but runs are not deterministic: that is what the confirmation is for.
    """
    if not (resolution > 0 and step > 0 and confirm >= 1 and max_trials >= 1):
        raise ValueError('resolution, step, confirm and max_trials must be positive')
    result = PushSearch()

    def snap(force: float) -> float:
        return min(max(resolution, resolution * round(force / resolution)), max_force)

    def run(force: float) -> bool:
        ok = bool(attempt(force))
        result.trials.append((force, ok))
        if ok:
            result.survived = force if result.survived is None else max(result.survived, force)
        else:
            result.fell = force if result.fell is None else min(result.fell, force)
        return ok

    def budget() -> bool:
        return len(result.trials) < max_trials

    force = snap(start)
    while budget():
        ok = run(force)
        if (result.survived is not None and result.fell is not None) \
                or (force >= max_force if ok else force <= resolution):
            break
        force, step = snap(force + step if ok else force - step), 2.0 * step
    lo, hi = result.survived, result.fell
    while lo is not None and hi is not None and hi - lo > resolution and budget():
        mid = snap(0.5 * (lo + hi))
        mid = mid if lo < mid < hi else lo + resolution
        lo, hi = (mid, hi) if run(mid) else (lo, mid)
    while lo is not None and hi is not None and budget() and len(result.runs_at(lo)) < confirm:
        if not run(lo):
            hi, lo = lo, (lo - resolution if lo - resolution >= resolution else None)
    result.survived, result.fell = lo, hi
    result.confirmed = (lo is not None and hi is not None and hi - lo <= resolution
                        and len(result.runs_at(lo)) >= confirm and all(result.runs_at(lo)))
    return result


def push_table(searches: Sequence[dict]) -> str:
    """
    Markdown table of push searches (dicts with controller, feedback scale, search).

    ``early`` (optional): the trial indices that fell before the push began,
    marked ``x*`` (a fall of the walk itself, not of the push).
    """
    lines = ['| controller | K1 feedback | largest survived (N) | runs at it | first fall (N) | '
             'trials (N: + survived, x fell, x* fell before the push) | confirmed |',
             '|---|---|---|---|---|---|---|']
    for s in searches:
        search: PushSearch = s['search']
        early = set(s.get('early', ()))
        at = search.runs_at(search.survived) if search.survived is not None else []
        trials = ', '.join(f"{f:.0f}{'+' if ok else 'x*' if i in early else 'x'}"
                           for i, (f, ok) in enumerate(search.trials))
        lines.append(f"| {s['controller']} | "
                     f"{'on' if s['feedback_gain_scale'] else 'off (scale 0)'} | "
                     f"{fmt(search.survived, digits=0)} | {sum(at)}/{len(at)} | "
                     f"{fmt(search.fell, digits=0)} | {trials} | "
                     f"{'yes' if search.confirmed else 'no'} |")
    return '\n'.join(lines)
