"""Agent selection during training by seeded flight tests on validation seeds (never the reported ones)."""

from __future__ import annotations

import json
import os
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from sb3_uam.evaluation.runner import VALIDATION_SEED, run_flights
from sb3_uam.evaluation.stats import summarise


class ValidationCallback(BaseCallback):
    """Every ``eval_freq`` environment steps, fly ``n_flights`` flight tests on seeds from ``seed`` and keep the best model.

    Learning swings between checkpoints, so the agent is selected by periodic validation; the seeds start at
    500000 by default, apart from the reported evaluation seeds (from 0).

    :param eval_freq: environment steps between validations (counted over all vectorised envs)
    :param n_flights: flight tests per validation
    :param env_kwargs: the airspace to validate in (as for ``UAMEnv``)
    :param best_model_path: where the best model is saved (``.zip`` added by SB3); None to keep no copy
    :param log_path: a JSON lines file with one validation summary per line, or None
    """

    def __init__(
        self,
        eval_freq: int,
        n_flights: int = 50,
        env_kwargs: dict[str, Any] | None = None,
        seed: int = VALIDATION_SEED,
        best_model_path: str | None = None,
        log_path: str | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if eval_freq < 1 or n_flights < 1:
            raise ValueError(f"eval_freq and n_flights must be >= 1, got {eval_freq} and {n_flights}")
        if seed < VALIDATION_SEED:
            raise ValueError(f"seed must be >= {VALIDATION_SEED} (validation seeds), got {seed}: seeds below are for reporting")
        self.eval_freq, self.n_flights, self.seed = eval_freq, n_flights, seed
        self.env_kwargs = dict(env_kwargs or {})
        self.best_model_path, self.log_path = best_model_path, log_path
        self.best_success = -1.0
        self._last_eval = 0
        if log_path and os.path.isfile(log_path):  # a resumed run keeps the best it had found
            with open(log_path) as f:
                previous = [json.loads(line) for line in f if line.strip()]
            if previous:
                self.best_success = max(entry["success_rate"] for entry in previous)

    def _on_training_start(self) -> None:
        self._last_eval = self.num_timesteps  # a resumed run validates eval_freq steps after where it stands

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last_eval >= self.eval_freq:
            self._last_eval = self.num_timesteps
            self.validate()
        return True

    def validate(self) -> dict[str, Any]:
        """Fly the validation flights now; log and keep the model if it is the best so far."""
        summary = summarise(run_flights(self.model, self.n_flights, self.seed, self.env_kwargs, progress=False))
        summary["timesteps"] = self.num_timesteps
        self.logger.record("validation/success_rate", summary["success_rate"])
        self.logger.record("validation/collision_rate", summary["collision_rate"])
        self.logger.record("validation/timeout_rate", summary["timeout_rate"])
        improved = summary["success_rate"] > self.best_success
        if improved:
            self.best_success = summary["success_rate"]
            if self.best_model_path:
                self.model.save(self.best_model_path)
        summary["best"] = improved
        if self.log_path:
            os.makedirs(os.path.dirname(os.path.abspath(self.log_path)), exist_ok=True)
            with open(self.log_path, "a") as f:
                f.write(json.dumps(summary) + "\n")
        if self.verbose:
            print(f"validation at {self.num_timesteps}: success {summary['success_rate']:.3f} (best {self.best_success:.3f})")
        return summary
