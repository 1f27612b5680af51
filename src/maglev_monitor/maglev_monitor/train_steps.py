"""A train's step out of its cars' gaps messages (plain Python, no ROS).

The plant publishes every car's gaps of a step together, on one topic per car
(``/maglev/car{i}/gaps``); each topic arrives in order, the topics independently of each other.
:class:`TrainSteps` holds the cars' gaps of each stamp until all are in and gives the step
whole. A stamp left incomplete when a later one completes will not complete (its missing car's
topic has gone past it): it is given up, and said, never taken in part.
"""
from __future__ import annotations

import numpy as np

#: stamps held incomplete at most (a broken publisher must not grow the monitor without bound)
MAX_PENDING = 1000


class TrainSteps:
    """Assembles each step's gaps of ``n_cars`` cars (car index n = 0 .. n_cars - 1).

    :meth:`add` returns ``(complete, given_up)``: ``complete`` is None or ``(stamp_ns, gaps)``
    with the cars' gaps concatenated in car order; ``given_up`` lists ``(stamp_ns, n)`` of the
    stamps abandoned, n the first car whose gaps never came."""

    def __init__(self, n_cars: int):
        self.n_cars = int(n_cars)
        self._pending = {}        # stamp -> [cars still missing, [each car's gaps or None]]

    def __contains__(self, ns) -> bool:
        return ns in self._pending

    def __len__(self) -> int:
        return len(self._pending)

    def clear(self):
        self._pending.clear()

    def add(self, n: int, ns: int, gaps):
        entry = self._pending.get(ns)
        if entry is None:
            entry = self._pending[ns] = [self.n_cars, [None] * self.n_cars]
        cars = entry[1]
        if cars[n] is None:
            entry[0] -= 1
        cars[n] = gaps                  # the same car's gaps said again: the newer stands
        given_up = []
        if entry[0] > 0:
            if len(self._pending) > MAX_PENDING:
                for t in sorted(self._pending)[:-MAX_PENDING]:
                    given_up.append((t, _first_missing(self._pending.pop(t)[1])))
            return None, given_up
        del self._pending[ns]
        # what is still held older than ns will not complete (held: the later stamps of a batch)
        for t in sorted(t for t in self._pending if t < ns):
            given_up.append((t, _first_missing(self._pending.pop(t)[1])))
        return (ns, np.concatenate(cars)), given_up


def _first_missing(cars) -> int:
    """The first car whose gaps are not in (``list.index(None)`` would compare arrays)."""
    return next(i for i, g in enumerate(cars) if g is None)
