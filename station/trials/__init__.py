"""Simulated grasp trials: a gripper alone closes on an object, lifts and shakes it; and the
one trial-function interface that datagen and evaluation use."""

from station.trials.config import (
    ContactModel,
    ObjectCompliance,
    SupportShape,
    TrialConfig,
    TrialConfigError,
    TrialCriteria,
    TrialPhysics,
    TrialProtocol,
    validate_trial_config,
)
from station.trials.protocol import (
    SimulatedTrials,
    TrialFn,
    TrialOutputError,
    TrialsUnavailable,
    TrialTarget,
    run_trials,
    targets_of,
)
from station.trials.result import TrialOutcome, TrialResult
from station.trials.run import run_grasp_trials

__all__ = [
    "ContactModel",
    "ObjectCompliance",
    "SupportShape",
    "TrialConfigError",
    "TrialCriteria",
    "TrialPhysics",
    "TrialProtocol",
    "validate_trial_config",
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
