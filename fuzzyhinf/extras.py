"""The optional dependencies: which extra of the package brings which library, and importing them.

The core install (``pip install fuzzyhinf``) designs, checks, simulates,
compares, reports and exports C.  The rest needs an extra
(``pyproject.toml``, ``[project.optional-dependencies]``):

- ``tune``: optuna, cmaes (``tune``, ``compare --tune-both``);
- ``studies``: pandas, pyarrow, SALib and the ``tune`` libraries
  (``montecarlo``, ``robustness`` and its worst-case search, the tables of
  ensembles, ``Result.to_pandas``);
- ``cluster``: distributed (``--dask-workers``, ``--scheduler``);
- ``fmu``: fmpy (``export fmu``: FMPy's FMI 2.0 headers);
- ``studio``: panel, bokeh (``studio``);
- ``all``: every extra above.

Every import of one of these libraries in fuzzyhinf goes through
:func:`require`, so a missing one is a :class:`~fuzzyhinf.errors.MissingExtraError`
naming the extra to install (exit 2 on the command line, one line), never a
bare ``ModuleNotFoundError``.
"""
from __future__ import annotations

import importlib

from .errors import MissingExtraError

__all__ = ["EXTRA_OF", "FEATURE_OF", "require"]

EXTRA_OF = {
    "optuna": "tune", "cmaes": "tune",
    "pandas": "studies", "pyarrow": "studies", "SALib": "studies",
    "distributed": "cluster", "dask": "cluster",
    "fmpy": "fmu",
    "panel": "studio", "bokeh": "studio",
    "selenium": "dev",  # the studio's browser tests and benchmark only (fuzzyhinf.studio_app.browser)
}
"""Top-level module of each optional library -> the extra of ``fuzzyhinf`` that installs it."""

FEATURE_OF = {
    "tune": "tuning (Optuna)", "studies": "Monte Carlo and robustness studies", "cluster": "a Dask cluster",
    "fmu": "an FMU (FMPy: the FMI 2.0 headers)", "studio": "the studio (Panel)", "dev": "driving a browser (Selenium)",
}
"""Extra -> what needs it, as the message of :class:`~fuzzyhinf.errors.MissingExtraError` says it."""


def require(module: str, *names: str, feature: str | None = None):
    """Import an optional library's module (or names from it), or say which extra installs it.

    ``require("optuna")`` is ``import optuna``; ``require("optuna.trial",
    "TrialState")`` is ``from optuna.trial import TrialState``; with several
    names the values come as a tuple, in order.

    Parameters
    ----------
    module : str
        A module of a library in :data:`EXTRA_OF` (``"optuna"``,
        ``"optuna.trial"``, ``"SALib.analyze.sobol"``).
    *names : str
        Names to take from the module (none: the module itself).
    feature : str, optional
        What needs it, for the message (default: the extra's,
        :data:`FEATURE_OF`, ``"tuning (Optuna)"``).

    Returns
    -------
    module, object or tuple
        The module; the one name's value; or a tuple of the names' values.

    Raises
    ------
    MissingExtraError
        When the module, or a library it imports, is not installed; the
        message ends with ``pip install 'fuzzyhinf[EXTRA]'``.
    KeyError
        When ``module`` belongs to no extra (a mistake in fuzzyhinf, not in the input).
    """
    extra = EXTRA_OF[module.split(".", 1)[0]]
    try:
        imported = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        raise MissingExtraError(extra, exc.name or module, feature or FEATURE_OF[extra]) from exc
    if not names:
        return imported
    values = tuple(getattr(imported, name) for name in names)
    return values[0] if len(values) == 1 else values
