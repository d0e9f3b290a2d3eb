"""A toy Python controller added the way docs/architecture.md says: one module, registered
through ``FURUTA_CONTROLLER_PLUGINS=toy_python:ToyPD`` (a class with ``name``, ``rate``,
``reset`` and ``step``; :mod:`furuta.control.external`).  It is a PD law on the arm plus a
constant push, called at its own rate, and counts its calls so that a test can see the hold:

    V = push - kp theta - kd theta'
"""

from __future__ import annotations


class ToyPD:
    """``V = push - kp theta - kd theta'`` at ``rate`` Hz (None: every loop sample)."""

    name = "toypd"

    def __init__(self, kp: float = 2.0, kd: float = 0.1, push: float = 1.0,
                 rate: float | None = 100.0):
        self.kp, self.kd, self.push, self.rate = float(kp), float(kd), float(push), rate
        self.calls = 0
        self.resets = 0

    def reset(self) -> None:
        self.resets += 1
        self.calls = 0

    def step(self, t: float, y) -> float:
        self.calls += 1
        return self.push - self.kp * float(y[0]) - self.kd * float(y[2])
