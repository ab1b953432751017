"""colift's exceptions.

Every error the Rust core reports becomes one of these:

* :class:`ColiftValueError` (a :class:`ValueError`): bad input -- an argument of the wrong
  shape or dtype, NaN or infinity, a parameter out of its physical range, a scenario key
  with a bad value, an LQR problem without a stabilizing solution. It carries ``.key``
  (the argument, field or dotted scenario key at fault, e.g. ``"Q"``, ``"m_ball"``,
  ``"runs[0].controller.horizon"``), ``.value`` (what was given) and ``.allowed`` (what is
  allowed, in words) where the Rust error names them, ``None`` otherwise.
* :class:`ColiftNumericalError` (an :class:`ArithmeticError`): numerics that failed on
  valid input (an iteration or decomposition that did not converge).

Both derive from :class:`ColiftError`.
"""

from __future__ import annotations

from typing import Any, Optional

__all__ = ["ColiftError", "ColiftValueError", "ColiftNumericalError"]


class ColiftError(Exception):
    """Base class of every colift exception."""

    key: Optional[str]
    value: Any
    allowed: Optional[str]

    def __init__(
        self,
        message: str,
        key: Optional[str] = None,
        value: Any = None,
        allowed: Optional[str] = None,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.key = key
        self.value = value
        self.allowed = allowed

    def __reduce__(self) -> Any:
        # Pickled whole (a Dask task's error keeps .key, .value, .allowed on the client).
        return (type(self), (self.message, self.key, self.value, self.allowed), self.__dict__)


class ColiftValueError(ColiftError, ValueError):
    """Bad input: ``.key`` names what is at fault, ``.value`` what was given and
    ``.allowed`` what is allowed (each ``None`` where the error does not say)."""


class ColiftNumericalError(ColiftError, ArithmeticError):
    """A numerical method failed on valid input (no convergence, a failed decomposition)."""
