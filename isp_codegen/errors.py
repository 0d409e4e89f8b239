"""Errors a user can fix: the CLI prints them as one `isp: error:` line, exit 2."""
from __future__ import annotations


class UserError(Exception):
    """Bad input (flag, config, CSV, parameter). The message says what and where."""


class SimulationDiverged(UserError):
    """The integration produced a non-finite state: the step is too large."""
