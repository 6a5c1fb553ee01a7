"""Baselines flown by the same evaluation code as the trained policies.

`polynomial`: minimum-snap trajectory along the guiding path, time-scaled to the platform's
limits, tracked by a geometric SE(3) controller (full state, no perception).
"""

from mjquad.baselines.polynomial import PolynomialPilot, PolynomialSettings, plan_polynomial
from mjquad.baselines.scripted import ConstantActionPilot, hover_action

BASELINES = {"polynomial": PolynomialPilot}

__all__ = ["BASELINES", "ConstantActionPilot", "PolynomialPilot", "PolynomialSettings",
           "hover_action", "plan_polynomial"]
