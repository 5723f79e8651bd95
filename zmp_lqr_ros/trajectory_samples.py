"""
A (re)plan's result: the solved plan sampled on its time grid (pure Python, no ROS).

:class:`TrajectorySamples` holds the sampled COM, ZMP and gains of one
(re)plan, :class:`Replan` the plan with its reference, samples and costs, and
:func:`sample_grid` the time grid: a point at every break, at most
``sample_period`` apart, as integer nanosecond offsets (so that message stamps
reproduce the sample times exactly).
"""

from dataclasses import dataclass, field
from typing import Dict, Optional, Tuple

import numpy as np

from zmp_lqr_ros.lqr import ZmpLqr
from zmp_lqr_ros.polynomials import segment_derivatives
from zmp_lqr_ros.validation import finite_float
from zmp_lqr_ros.zmp_plan import points_from_block
from zmp_lqr_ros.zmp_reference import ZmpReference

NS_PER_S = 1_000_000_000
LEFT_LIMIT_NS = 1000  # a left-limit point sits 1 us before its break


@dataclass
class TrajectorySamples:
    """
    A solved (re)plan sampled on its time grid.

    Times t = (start_ns + offsets_ns) * 1e-9 on the session's time axis;
    arrays (m, 2) unless noted; gains (m, 32): k2 (2), s2 (4), K1 (8, row
    major), S1 (16, row major), zmp_final (2).
    """

    start_ns: int
    offsets_ns: np.ndarray
    times: np.ndarray
    com: np.ndarray
    com_velocity: np.ndarray
    com_acceleration: np.ndarray
    zmp: np.ndarray
    zmp_velocity: np.ndarray
    zmp_acceleration: np.ndarray
    s2: np.ndarray
    k2: np.ndarray
    gains: np.ndarray
    com_z: float
    ground_z: float


@dataclass
class Replan:
    """
    Result of one (re)plan: the exact plan, its reference, samples, and costs.

    ``reference`` is built on first use, and so is ``plan`` when the replan
    was sampled from an earlier plan of the same reference or from the
    placement responses (a restart, see WalkingSession.replan): the same
    truncation and solve, on the same inputs; after a restart from the
    responses ``full_reference`` is built on first use too.
    """

    cause: str
    start: float
    samples: TrajectorySamples
    steps_taken: int
    steps_remaining: int
    x0: np.ndarray
    x0_source: str
    _full: object   # the uncut reference from the plan start t0, or a function building it
    lqr: ZmpLqr
    durations: Dict[str, float] = field(default_factory=dict)
    stale: Dict[str, float] = field(default_factory=dict)  # measurement -> age (s), not used
    _reference: Optional[ZmpReference] = None
    _plan: Optional[object] = None
    _block: Optional[np.ndarray] = None   # the samples' ZmpPlan.sample_block (restarts)

    @property
    def full_reference(self) -> ZmpReference:
        """Return the uncut reference, from the plan start t0 (built on first use)."""
        if not isinstance(self._full, ZmpReference):
            self._full = self._full()
        return self._full

    @property
    def reference(self) -> ZmpReference:
        """Return the ZMP reference from ``start`` on (the full one cut at start)."""
        if self._reference is None:
            full = self.full_reference
            self._reference = full.truncated(self.start) if self.start > full.t_start else full
        return self._reference

    @property
    def plan(self):
        """Return the exact ZmpPlan of the reference from x0 (solved on first use)."""
        if self._plan is None:
            reference = self.reference
            self._plan = self.lqr.solve_trusted(reference.breaks, reference.coefs, self.x0)
        return self._plan


def sample_grid(breaks: np.ndarray, sample_period: float,
                coefs: Optional[np.ndarray] = None,
                left_limits: bool = False) -> Tuple[np.ndarray, np.ndarray]:
    """
    Sample times of a piecewise polynomial: every break, at most sample_period apart.

    Returns (offsets_ns, segment): integer nanosecond offsets from breaks[0]
    (strictly increasing) and the polynomial segment each point belongs to
    (the last point, at the final break, belongs to the last segment).  Each
    segment is split into ceil(dt / sample_period) equal parts.  With coefs
    (n, k+1, d), where the polynomial's first or second derivative jumps at
    an interior break a second point is put 1 us before that break, carrying
    the left-sided limits (segment j - 1): so interpolating from each point's
    position, velocity and acceleration never mixes two segments.  With
    left_limits=True that point is put before every interior break (the grid
    then depends on the breaks only).
    """
    sample_period = finite_float(sample_period, 'sample_period')
    if sample_period <= 0.0:
        raise ValueError('sample_period must be positive, got %g' % sample_period)
    breaks = np.asarray(breaks, dtype=float)
    rel = breaks - breaks[0]
    dt = np.diff(rel)
    n = dt.size
    parts = np.ceil(dt / sample_period - 1e-9).astype(np.int64)
    parts[parts < 1] = 1
    starts = np.cumsum(parts) - parts
    total = int(starts[-1] + parts[-1])
    seg = np.empty(total + 1, dtype=np.int64)
    seg[:total] = np.repeat(np.arange(n), parts)
    seg[total] = n - 1
    sub = seg[:total]
    t = np.empty(total + 1)
    t[:total] = rel[sub] + dt[sub] * ((np.arange(total) - starts[sub]) / parts[sub])
    t[total] = rel[-1]
    ns = np.rint(t * 1e9).astype(np.int64)
    if left_limits and n > 1:
        at = starts[1:]
        ns = np.insert(ns, at, ns[at] - LEFT_LIMIT_NS)
        seg = np.insert(seg, at, np.arange(n - 1))
    elif coefs is not None and n > 1:
        coefs = np.asarray(coefs, dtype=float)
        _, left_v, left_a = segment_derivatives(coefs, np.arange(n - 1), dt[:-1], 2)
        order = coefs.shape[1]
        right_v = coefs[1:, 1] if order > 1 else np.zeros_like(left_v)
        right_a = 2.0 * coefs[1:, 2] if order > 2 else np.zeros_like(left_v)
        scale = 1e-12 * (1.0 + np.abs(right_v).max() + np.abs(right_a).max())
        jump = (np.abs(left_v - right_v) + np.abs(left_a - right_a)).max(axis=1) > scale
        j = np.flatnonzero(jump) + 1  # interior breaks where a derivative jumps
        if j.size:
            at = starts[j]
            ns = np.insert(ns, at, ns[at] - LEFT_LIMIT_NS)
            seg = np.insert(seg, at, j - 1)
    keep = np.empty(ns.size, dtype=bool)
    keep[0] = True
    np.greater(ns[1:], ns[:-1], out=keep[1:])
    if not keep.all():
        ns, seg = ns[keep], seg[keep]
    return ns, seg


class PlanSampling:
    """
    Sampling a solved plan on the full reference's grid, for a WalkingSession.

    A mixin: it uses the session's ``sample_period``, ``lqr``,
    ``ground_z()`` and its caches ``_grid_cache`` and ``_gains_cache``.
    """

    def _sample(self, plan, full: ZmpReference, start_ns: int
                ) -> Tuple[TrajectorySamples, np.ndarray]:
        """
        Sample a plan from start_ns on, in one pass over the points.

        The grid of the full reference (from t0, a left-limit point before
        every interior break) depends on the timing only and is cached; a
        replan takes the points after now and puts one at now.  The ZMP and
        its derivatives, the COM, u, s2 and k2 come from one pass
        (ZmpPlan.sample_block, on the grid's segments: no search).  Returns
        the samples and their block.
        """
        grid_ns, grid_seg, grid_t = self._grid(full)
        i = int(np.searchsorted(grid_ns, start_ns, side='right'))
        m = grid_ns.size - i + 1
        offsets = np.concatenate(([0], grid_ns[i:] - start_ns))
        t = np.concatenate(([start_ns * 1e-9], grid_t[i:]))   # = (start_ns + offsets) * 1e-9
        # the plan's segments are the full reference's from the one containing start on
        # (truncated re-expands it about start): shift the grid's segment indices
        seg = np.concatenate(([0], grid_seg[i:] - (full.coefs.shape[0] - plan.coefs.shape[0])))
        np.maximum(seg, 0, out=seg)
        block = plan.sample_block(t, seg)          # one pass: reference, COM, u, s2, k2
        gains = np.empty((m, 32))
        gains[:, 0:6] = block[:, 6:12]              # k2, s2
        gains[:, 6:30] = self._constant_gains()
        gains[:, 30:32] = plan.zmp_final
        return self._samples(start_ns, offsets, t, block, gains), block

    def _grid(self, full: ZmpReference) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return the full reference's sample grid: stamps (ns), segments, times (s).

        From t0, a left-limit point before every interior break; it depends on
        the timing only and is cached.
        """
        cache = self._grid_cache
        # a rebuild after a touchdown keeps the layout's breaks (the same array object)
        if cache is None or cache[1] != self.sample_period or not (
                cache[0] is full.breaks or np.array_equal(cache[0], full.breaks)):
            off, seg = sample_grid(full.breaks, self.sample_period, left_limits=True)
            grid_ns = int(round(full.breaks[0] * 1e9)) + off
            cache = self._grid_cache = (full.breaks, self.sample_period, grid_ns, seg,
                                        grid_ns * 1e-9)
        return cache[2], cache[3], cache[4]

    def _samples(self, start_ns: int, offsets: np.ndarray, t: np.ndarray, block: np.ndarray,
                 gains: np.ndarray) -> TrajectorySamples:
        """Return the samples whose arrays are views of a ZmpPlan.sample_block and gains."""
        p = points_from_block(block)
        ground = self.ground_z()
        return TrajectorySamples(start_ns, offsets, t, p.com, p.com_velocity,
                                 p.com_acceleration, p.zmp, p.zmp_velocity, p.zmp_acceleration,
                                 p.s2, p.k2, gains, ground + self.lqr.com_height, ground)

    def _constant_gains(self) -> np.ndarray:
        """Return K1 and S1 row-major (24,), the gain columns that only an LQR build changes."""
        if self._gains_cache is None or self._gains_cache[0] is not self.lqr:
            self._gains_cache = (self.lqr, np.concatenate([self.lqr.K1.reshape(-1),
                                                           self.lqr.S1.reshape(-1)]))
        return self._gains_cache[1]
