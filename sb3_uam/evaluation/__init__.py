"""Seeded flight tests with statistics (the evaluation protocol of the design)."""

from sb3_uam.evaluation.callbacks import ValidationCallback
from sb3_uam.evaluation.policies import load_model, make_policy
from sb3_uam.evaluation.runner import EVALUATION_SEED, VALIDATION_SEED, FlightRecord, fly, run_flights
from sb3_uam.evaluation.stats import format_table, summarise, wilson_interval

__all__ = [
    "EVALUATION_SEED",
    "VALIDATION_SEED",
    "FlightRecord",
    "ValidationCallback",
    "fly",
    "format_table",
    "load_model",
    "make_policy",
    "run_flights",
    "summarise",
    "wilson_interval",
]
