"""What every driver returns below the log: the raw records of an integration
(``Trajectory``) and the error of a run whose state stopped being finite
(``DivergenceError``, carrying the partial log).  The drivers (``simulate``,
``simulate_chain``, ``closed_loop_chain``, ``prescribed``, ``exact_run``) import these from
here, so none imports another for them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsim.results.log import Log


class DivergenceError(RuntimeError):
    """The state stopped being finite; ``log`` holds the run up to that point."""

    def __init__(self, message: str, log: Log) -> None:
        super().__init__(message)
        self.log = log


@dataclass(frozen=True)
class Trajectory:
    """Raw result of ``run_batch``: t (R,), X (R, B, 2N+3), torque (R, B); n_done steps;
    ``records`` (R, B, k) the log's values that the plant's integration made itself (its
    ``outputs(X, records)`` takes them), or None."""

    t: np.ndarray
    X: np.ndarray
    torque: np.ndarray
    n_done: int
    records: np.ndarray | None = None

