"""fuzzyhinf studio: design by moving poles, with the exact verdict and a simulation live.

The page (Panel on a Bokeh server) takes the poles of A1 and of the observer
(dragged on the pole map or typed), α, λ, γ1, γ2 (log sliders), the case A–J,
the controller (proposed or competitor) and a sample time (empty: continuous),
and shows the Hurwitz tests, the SPR verdict of docs/equations.md §7 (the numeric sweep at
once, then the exact proof with the Re G(jω) numerator and the KYP margin), the
placed and the effective tracking poles (docs/equations.md §4), the premise estimates that
fail as warnings (docs/equations.md §16), the sampled-data check when sampled, the pole map
with the linearised error loop, Re H(jω)L(jω), and a simulation with its
metrics and y, u, v.
"Save design" downloads what ``fuzzyhinf design place`` writes for the same
values; "Load" reads a design file.  The URL query holds the state.

Entry points
------------
:func:`studio`
    The page as a Panel object, for Jupyter (``fuzzyhinf.studio(design)``).
:func:`fuzzyhinf.studio_app.server.serve`
    The server behind ``fuzzyhinf studio DESIGN.json``.

Panel and Bokeh load only here (``pip install 'fuzzyhinf[studio]'``).
"""
from __future__ import annotations

import os

from ..extras import require

__all__ = ["studio"]


def studio(design, query: str | None = None):
    """The studio page for ``design``, to show in Jupyter (or serve with ``panel``).

    Parameters
    ----------
    design : Design or path-like
        The base design (a loaded design or a design file).
    query : str, optional
        A state as a URL query (``"poles=-10,-12&observer_poles=-30,-40&alpha=20"``); what it
        does not give comes from the design.

    Returns
    -------
    panel.viewable.Viewable
        The page; its ``studio_page`` attribute is the :class:`~fuzzyhinf.studio_app.page.StudioPage`.

    Raises
    ------
    MissingExtraError
        Without Panel (an ImportError): ``pip install 'fuzzyhinf[studio]'``.
    DesignError
        When ``design`` is a file that cannot be read as a design.
    """
    pn = require("panel", feature="fuzzyhinf.studio")
    from ..design import Design, load_design
    from .page import StudioPage

    if isinstance(design, Design):
        source = design.source or design.name
    else:
        source = os.fspath(design)
        design = load_design(design)
    pn.extension(notifications=False)
    page = StudioPage(design, source, query=query)
    page.layout.studio_page = page
    return page.layout
