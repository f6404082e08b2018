"""Exceptions raised by mrid.

Every exception subclasses :class:`MridError` and a builtin, so callers can catch
either.  The CLI maps :class:`InputError` subclasses (bad input from the user) to
exit status 2 and :class:`ComputationError` subclasses (a computation that failed)
to exit status 1.
"""

from __future__ import annotations


class MridError(Exception):
    """Base class of every mrid error."""


class InputError(MridError, ValueError):
    """Bad input from the user: a file, a field or an argument is wrong (exit status 2)."""


class ComputationError(MridError, RuntimeError):
    """A computation that failed on valid input (exit status 1)."""


class MemoryLimitError(ComputationError, MemoryError):
    """An input needs more memory than this process may use (exit status 1)."""


class LoopFormatError(InputError):
    """A loop file (CSV, HDF5, directory) cannot be read or holds invalid data."""


class UnitError(InputError):
    """A unit string cannot be parsed or does not fit the quantity."""


class SegmentationError(InputError):
    """A record holds no full, usable cycle."""


class ModelError(InputError):
    """An unknown model or an invalid parameter value."""


class TableError(InputError):
    """A parameter table is malformed, from another model/version, or holds NaN."""


class ExtrapolationError(TableError):
    """A current outside the table's measured range was asked for without clamping."""


class FitError(ComputationError):
    """A fit did not converge or produced no usable result."""


class SimulationError(ComputationError):
    """A closed-loop simulation diverged or produced non-finite values."""


class IntegrationWarning(RuntimeWarning):
    """An adaptive integrator accepted steps at its step-size floor or iteration cap
    (the result may be less accurate than its tolerance)."""
