"""Errors a user can fix: the CLI prints them as one `isp: error:` line, exit 2."""
from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager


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


@contextmanager
def handling(what: str) -> Iterator[None]:
    """Name ``what`` (a file, a key) in the catch-all's line for any error raised inside.

    The innermost ``handling`` names it: an exception keeps the first name it meets on
    its way out (``cli.main`` prints ``isp: error: WHAT: ...``). A UserError, which
    names its own file and key, is left as it is.
    """
    try:
        yield
    except UserError:
        raise
    except Exception as exc:
        if getattr(exc, "isp_handling", None) is None:
            try:
                exc.isp_handling = what
            except AttributeError:  # an exception type without a __dict__
                pass
        raise


def handled(exc: BaseException) -> str | None:
    """What was being handled when ``exc`` was raised (see :func:`handling`), or None."""
    return getattr(exc, "isp_handling", None)
