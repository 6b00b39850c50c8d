"""The table of docs/guarantees.md: the shipped examples' status for each premise of the theorem.

Every entry comes from the two commands a user runs on a design: ``fuzzyhinf check-spr DESIGN --json``
(the ``premises`` and, per sample time, ``sampled_data``: :func:`fuzzyhinf.checks.check_design`) and
``fuzzyhinf simulate DESIGN --json`` (case A: ``universes``).  From the repository root::

    PYTHONPATH=. .venv/bin/python docs/guarantees_table.py

prints the Markdown table; ``tests/test_guarantees.py`` checks that docs/guarantees.md holds it.
"""
from __future__ import annotations

import sys

DESIGNS = ("trolley", "third_order", "rate_actuator", "pendulum")
#: Sample times tried for premise (h), as multiples of each design's dt.
MULTIPLES = (1, 2, 3, 4, 5, 10, 20, 50, 100, 200, 300)
ROWS = (("a", "(a) H(s)L(s) SPR, KYP P B_c = C"), ("b", "(b) A1, A2 Hurwitz"),
        ("loop", "§7 frozen-θ loop (necessary)"), ("c", "(c) z in the universes (case A run)"),
        ("d", "(d) θ* inside the projection sets"), ("e", "(e) slow adaptation"),
        ("f", "(f) filtered robust terms"), ("g", "(g) error observer form"),
        ("h", "(h) no sampling (sampled-data check)"))


def _yes(flag) -> str:
    return {True: "yes", False: "**no**", None: "?"}[flag]


def _universes(result) -> str:
    out = [(n, u) for n, u in result.universes.items() if u["fraction_outside"] > 0]
    if not out:
        return "stays inside"
    return "leaves: " + "; ".join(f"{n} {100 * u['fraction_outside']:.2g} % of the run, to {u['value']:.3g} "
                                  f"on [{u['range'][0]:g}, {u['range'][1]:g}]" for n, u in out)


def _sampled(design) -> str:
    from fuzzyhinf.sampled_check import check_sampled_loop

    good, bad = None, None
    for q in MULTIPLES:
        if q * design.dt > design.T:
            break
        s = check_sampled_loop(design, q * design.dt)
        if not s.stable:
            bad = s
            break
        good = s
    text = "not covered (emulation); linear check "
    if good is not None:
        text += f"stable up to T_s = {good.sample_time * 1e3:g} ms"
    if bad is not None:
        text += f", unstable at {bad.sample_time * 1e3:g} ms (ρ = {bad.spectral_radius:.4g})"
    elif good is not None:
        text += " at every T_s tried"
    return text


def column(name: str) -> dict:
    """The entries of one design, by premise key."""
    import fuzzyhinf as fh
    from fuzzyhinf.checks import check_design

    design = fh.load_design(f"design/{name}.json")
    check = check_design(design)
    p = {x.key: x for x in check.premises}
    kyp = p["a-kyp"].holds
    out = {"a": f"proved {_yes(p['a'].holds)}; KYP {'found' if kyp else 'not found'}",
           "b": f"proved {_yes(p['b'].holds)}",
           "loop": f"{check.error_loop_form} form: {'stable' if p['loop'].holds else '**unstable**'}",
           "c": _universes(fh.simulate(design, "A")),
           "e": f"γ = ({', '.join(f'{float(g):g}' for g in design.gamma)}): not checkable",
           "f": f"not covered (direct, n = {design.n})" if design.n > 1 else "covered (n = 1)",
           "g": "yes (error form)" if design.observer_form == "error" else "**no**: model form (separation)",
           "h": _sampled(design)}
    d = p["d"].detail.split(" (estimates: ")[0].split("; f and g")[0]
    out["d"] = (f"estimated: **no**: {d}" if p["d"].holds is False else f"estimated: yes ({d})")
    return out


def table(names=DESIGNS) -> str:
    cols = [column(n) for n in names]
    lines = ["| premise | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for key, label in ROWS:
        lines.append(f"| {label} | " + " | ".join(c[key].replace("|", "\\|") for c in cols) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(table(sys.argv[1:] or DESIGNS))
