"""Evaluation of policies and baselines: rollouts, metrics, reports, comparison and plots."""

from mjquad.evaluation.evaluate import Evaluation, evaluate
from mjquad.evaluation.pilots import PolicyPilot, load_pilot

__all__ = ["Evaluation", "PolicyPilot", "evaluate", "load_pilot"]
