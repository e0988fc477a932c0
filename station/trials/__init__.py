"""Simulated grasp trials: a gripper alone closes on an object, lifts and shakes it; and the
one trial-function interface that datagen and evaluation use."""

from station.trials.protocol import (
    SimulatedTrials,
    TrialFn,
    TrialOutputError,
    TrialsUnavailable,
    TrialTarget,
    run_trials,
    targets_of,
)
from station.trials.trial import TrialConfig, TrialOutcome, TrialResult, run_grasp_trials

__all__ = [
    "SimulatedTrials",
    "TrialConfig",
    "TrialFn",
    "TrialOutcome",
    "TrialOutputError",
    "TrialResult",
    "TrialTarget",
    "TrialsUnavailable",
    "run_grasp_trials",
    "run_trials",
    "targets_of",
]
