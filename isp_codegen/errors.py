"""Errors a user can fix: the CLI prints them as one `isp: error:` line, exit 2."""
from __future__ import annotations


class UserError(Exception):
    """Bad input (flag, config, CSV, parameter). The message says what and where."""


class SimulationDiverged(UserError):
    """The integration produced a non-finite state.

    ``t`` is the simulated time of the first non-finite state [s], ``step`` its
    step index (from 1) and ``states`` the names of the components that went
    non-finite (``q[roll]``), when known; ``controller`` the controller flown.
    """

    def __init__(self, message: str, *, t: float | None = None, step: int | None = None,
                 states: tuple[str, ...] = (), controller: str | None = None):
        super().__init__(message)
        self.t, self.step, self.states, self.controller = t, step, tuple(states), controller
