"""Simulated grasp trials: a gripper alone closes on an object, lifts and shakes it."""

from station.trials.trial import TrialConfig, TrialOutcome, TrialResult, run_grasp_trials

__all__ = ["TrialConfig", "TrialOutcome", "TrialResult", "run_grasp_trials"]
