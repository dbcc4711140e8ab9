"""The fluxcal error and warning hierarchy.

Every error raised on bad user input derives from :class:`FluxcalError`, which is
also a :class:`ValueError`.  The CLI turns any :class:`FluxcalError` into one line on
stderr and exit status 2.  Messages follow four parts: *what* (file and row or
field), *expected*, *found*, and, where there is one, *how to fix*.
"""

from __future__ import annotations

__all__ = [
    "ConvergenceError",
    "ConvergenceWarning",
    "FluxcalError",
    "FluxcalWarning",
    "IdentifiabilityError",
    "IllConditionedWarning",
    "InputError",
]


class FluxcalError(ValueError):
    """Base class of all fluxcal errors about inputs or designs."""


class InputError(FluxcalError):
    """A file, argument or value that does not meet its specification.

    Parameters
    ----------
    source : str
        The file (or ``"--option"``) the problem is in.
    where : str or None
        The row, key or field, e.g. ``"row 12, column 'mx'"``.
    expected : str
        What was expected.
    found : object
        What was found (formatted with ``repr`` for non-strings).
    fix : str, optional
        How to fix it.
    """

    def __init__(self, source: str, where: str | None, expected: str, found: object,
                 fix: str | None = None) -> None:
        self.source = str(source)
        self.where = where
        self.expected = expected
        self.found = found
        self.fix = fix
        super().__init__(self._format())

    def _format(self) -> str:
        found = self.found if isinstance(self.found, str) else repr(self.found)
        head = self.source if not self.where else f"{self.source}: {self.where}"
        msg = f"{head}: expected {self.expected}, found {found}"
        if self.fix:
            msg += f" ({self.fix})"
        return " ".join(msg.split("\n"))


class IdentifiabilityError(FluxcalError):
    """A design (set of setups, orientations, events) cannot determine every parameter.

    Parameters
    ----------
    message : str
        One-line explanation naming the undetermined combination of parameters.
    combinations : list of str
        The undetermined parameter combinations, human-readable.
    """

    def __init__(self, message: str, combinations: list[str] | None = None) -> None:
        self.combinations = list(combinations or [])
        super().__init__(" ".join(message.split("\n")))


class ConvergenceError(FluxcalError):
    """An iterative estimator failed to converge and no usable result exists."""


class FluxcalWarning(UserWarning):
    """Base class of fluxcal warnings."""


class IllConditionedWarning(FluxcalWarning):
    """The design matrix is ill-conditioned; estimates may be unstable."""


class ConvergenceWarning(FluxcalWarning):
    """An iterative estimator stopped before meeting its tolerance."""
