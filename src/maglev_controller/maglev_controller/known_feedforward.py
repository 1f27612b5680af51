"""The known events' feedforward of a run, step by step (plain Python, no ROS).

:class:`maglev_core.analysis.event.KnownFeedforward` is the dynamic inverse of the linear model
at one equilibrium; :class:`RunFeedforward` advances it once per step of the run the controller
answers, whatever the frames of the process: the same voltages again for a step said again, a new
equilibrium (the steady load changed) with the same car-body motion, and from rest after the
clock went back (a new run)."""
from __future__ import annotations

#: the clock went back by more than this (ns): a new run
NEW_RUN_NS = 1_000_000_000


class RunFeedforward:
    """The known events' voltage changes (V, 16) of each step of a run."""

    def __init__(self, params):
        self.params = params
        self._kf = None          # KnownFeedforward at the load below
        self._load = None
        self._ns = None          # the step last advanced for
        self._u = None           # its voltages

    def voltages(self, ns: int, load, eq, increment, period_s: float):
        """The voltages for the step stamped ``ns`` at the steady ``load`` (its equilibrium ``eq``)
        with the known events' load ``increment`` (its ``lift``, ``moment``) of the sample applying
        then, the loop's control period ``period_s``."""
        from maglev_core.analysis.event import KnownFeedforward
        if self._kf is not None and self._ns is not None and ns < self._ns - NEW_RUN_NS:
            self._kf = None                          # a new run
        if self._kf is None or self._load != load:
            z = None if self._kf is None else self._kf.z
            self._kf = KnownFeedforward(self.params, eq, period_s)
            if z is not None:
                self._kf.z = z                       # a new equilibrium: the same car-body motion
            else:
                self._ns = None
            self._load = load
        if self._ns is not None and ns <= self._ns:
            return self._u                           # the step said again (or an old one): the same
        self._u = self._kf.voltages((increment.lift, increment.moment))
        self._ns = ns
        return self._u
