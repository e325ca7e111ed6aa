"""What the mock reports of its state: the truth delayed by the telemetry latency, through
the estimator model (:mod:`sitl_mock.estimator`); the optional white noise of
``MockConfig.noise`` is added per message (:meth:`Environment.add_noise`). The autopilot's own
loops fly on the same estimator without the latency (:meth:`ReportedState.control_estimate`).
Deterministic in the seed and the simulated time."""

from __future__ import annotations

import collections

from sitl_mock.config import MockConfig
from sitl_mock.dynamics import BodyState
from sitl_mock.estimator import Estimator

#: how much truth beyond the latency the history keeps (s): a margin for the look-up
HISTORY_MARGIN_S = 0.05


class ReportedState:
    """The estimate a client is told: the latency's history of the truth and the estimator
    model (made on first use, restarted at a reboot and at lockstep's engagement)."""

    def __init__(self, config: MockConfig) -> None:
        self._cfg = config
        self._latency_s = config.latency_s
        self._history: collections.deque[tuple[float, BodyState]] = collections.deque()
        #: the estimator model (None until first used)
        self._estimator: Estimator | None = None
        #: simulated time at which the estimator's error processes start (lockstep: the
        #: engagement)
        self._origin_s = 0.0

    def restart(self, origin_s: float) -> None:
        """The estimator's error processes start afresh at simulated time ``origin_s``."""
        self._estimator, self._origin_s = None, origin_s

    def reset(self) -> None:
        """A reboot: no history, the estimator afresh from t = 0."""
        self._history.clear()
        self.restart(0.0)

    def record(self, t_s: float, truth: BodyState) -> None:
        """Keep the truth at ``t_s`` for the latency's look-up (call only with a latency)."""
        history = self._history
        history.append((t_s, truth))
        while history and history[0][0] < t_s - self._latency_s - HISTORY_MARGIN_S:
            history.popleft()

    def _model(self) -> Estimator:
        if self._estimator is None:
            self._estimator = Estimator(self._cfg.estimator, self._cfg.seed)
        return self._estimator

    def control_estimate(self, t_s: float, truth: BodyState) -> BodyState:
        """The estimate the autopilot's own loops fly on at ``t_s`` (no telemetry latency)."""
        return self._model().estimate(t_s - self._origin_s, truth)

    def estimated(self, t_s: float, truth: BodyState) -> BodyState:
        """The estimator's report at ``t_s`` without the extra noise: the truth delayed by the
        latency (``truth`` itself without one), through the estimator model."""
        s = truth
        if self._latency_s > 0 and self._history:
            t_want = t_s - self._latency_s
            for t, st in self._history:
                if t >= t_want:
                    s = st
                    break
        if self._cfg.estimator.enabled:
            s = self._model().estimate(t_s - self._origin_s, s)
        return s
