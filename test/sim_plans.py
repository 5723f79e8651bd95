"""Test helper: a core plan behind the query methods PyBulletBackend samples."""

from zmp_lqr_ros.robot.reference_sample import PlanSampler
from zmp_lqr_ros.trajectory_interpolation import PlanPoint


class SampledPlan:
    """A core plan behind the query methods the backend samples (tabulated once)."""

    def __init__(self, plan):
        self._sampler = PlanSampler(plan)
        self.t_start = float(plan.breaks[0])
        self.K1, self.S1 = self._sampler.K1, self._sampler.S1
        self.zmp_final = self._sampler.zmp_final
        self._t, self._sample = None, None

    def _at(self, t):
        if t != self._t:
            self._t, self._sample = t, self._sampler(t)
        return self._sample

    def at(self, t):
        sample = self._at(t)
        return PlanPoint(sample.com, sample.com_velocity, sample.com_acceleration, sample.zmp,
                         sample.k2, sample.s2)

    def com(self, t):
        return self._at(t).com

    def com_velocity(self, t):
        return self._at(t).com_velocity

    def com_acceleration(self, t):
        return self._at(t).com_acceleration

    def zmp(self, t):
        return self._at(t).zmp

    def k2(self, t):
        return self._at(t).k2

    def s2(self, t):
        return self._at(t).s2
