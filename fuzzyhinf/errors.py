"""The errors bad input becomes (exit 2 on the command line).

:class:`DesignError` for the content of a design; :class:`OptionError` for a
command-line option, a function argument that plays the same part, or an
environment variable; :class:`MissingExtraError` for a feature whose optional
dependencies (an extra of the package, ``fuzzyhinf[tune]``) are not installed.
Kept apart from :mod:`fuzzyhinf.design` so that the modules the design loader
uses (plants, the expression parser) can raise them without importing the
loader.
"""
from __future__ import annotations

import json
import math
import numbers
from typing import Any

from .formatting import json_default, number_text

__all__ = ["DesignError", "OptionError", "MissingExtraError", "short_repr"]


class DesignError(ValueError):
    """A design document that cannot be used.

    Attributes
    ----------
    field : str
        Dotted path of the offending field (``"controller.K[1]"``), or ``""``
        for the whole document.
    value : object
        The offending value as it was read.
    expected : str
        What the field should hold.
    """

    def __init__(self, field: str, value: Any, expected: str):
        self.field = field
        self.value = value
        self.expected = expected
        where = f"field '{field}'" if field else "design"
        shown = short_repr(value)
        super().__init__(f"{where}: got {shown}; expected {expected}")


class OptionError(ValueError):
    """A command-line option, an option-like argument or an environment variable with a bad value.

    Kept apart from :class:`DesignError` (the content of a design); the
    command line reports both the same way (exit 2, one line).

    Attributes
    ----------
    option : str
        ``"--runs"``, ``"threads"``, or ``"$FUZZYHINF_THREADS"`` for an environment variable.
    value : object
        The offending value as it was given.
    expected : str
        What the option should hold.
    """

    def __init__(self, option: str, value: Any, expected: str):
        self.option = option
        self.value = value
        self.expected = expected
        if option.startswith("$"):
            text = f"{option[1:]} = {value!r}: expected {expected}"
        else:
            text = f"field '{option}': got {short_repr(value)}; expected {expected}"
        super().__init__(text)

    @property
    def field(self) -> str:
        """The option, as :attr:`DesignError.field` names a field (for code that reports either)."""
        return self.option


class MissingExtraError(ImportError):
    """A feature whose optional dependencies are not installed: the extra to install, named.

    Raised by :func:`fuzzyhinf.extras.require` (the one place that knows which
    extra brings which library); an :class:`ImportError`, so ``except
    ImportError`` still catches it.  The message ends with the line that
    installs it, ``pip install 'fuzzyhinf[tune]'``.

    Attributes
    ----------
    extra : str
        The extra of the package that brings the library (``"tune"``).
    module : str
        The module that could not be imported (``"optuna"``).
    feature : str
        What needed it (``"tuning"``).
    """

    def __init__(self, extra: str, module: str, feature: str = "this feature"):
        self.extra, self.module, self.feature = extra, module, feature
        super().__init__(f"{feature} needs {module}, which is not installed: pip install 'fuzzyhinf[{extra}]'",
                         name=module)

    @property
    def install(self) -> str:
        """The command that installs the extra: ``pip install 'fuzzyhinf[tune]'``."""
        return f"pip install 'fuzzyhinf[{self.extra}]'"


def short_repr(value: Any) -> str:
    """``value`` as JSON (a string as its repr), cut to 80 characters.

    Exact numbers and NumPy values are written as decimals
    (:func:`fuzzyhinf.formatting.json_default`), never as ``p/q`` or ``np.float64(…)``.
    """
    if isinstance(value, str):
        text = repr(value)
    elif isinstance(value, numbers.Number) and not isinstance(value, (bool, int, float)) or (
            isinstance(value, float) and not math.isfinite(value)):
        text = number_text(value)  # a Rational, a NumPy scalar, a complex, inf or nan
    else:
        try:
            text = json.dumps(value, default=json_default)
        except (TypeError, ValueError):  # a circular or otherwise unserialisable value
            text = str(value)
    return text if len(text) <= 80 else text[:77] + "..."
