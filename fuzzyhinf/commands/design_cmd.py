"""``fuzzyhinf design place|validate ...``: write and inspect design files."""
from __future__ import annotations

import argparse
import json
import re

from ..design import load_design, save_design, to_json_number
from ..errors import OptionError
from ..files import check_output_file
from ..formatting import number_text
from . import options

__all__ = ["register", "place_handler", "validate_handler"]

_NUM = r"(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?"
_ONE = rf"{_NUM}([+-]{_NUM}j)?"
_POLE = re.compile(rf"^-{_ONE}(,[+-]?{_ONE})*,?$")


def _poles(values) -> list[str]:
    """Pole arguments, given as separate words or comma-separated."""
    return [p for v in values for p in v.split(",") if p.strip()]


def register(subparsers) -> None:
    p = subparsers.add_parser("design", help="place poles into a design file, or validate one",
                              description="Write and inspect design files (format fuzzyhinf.design/1).")
    sub = p.add_subparsers(dest="design_command", metavar="ACTION", parser_class=type(p))
    sub.required = True

    pl = sub.add_parser(
        "place", help="compute K and K0 from poles and write a design",
        description="Place the eigenvalues of A1 = A0 - B K^T (--poles) and of A2 = A0 - K0 C^T "
                    "(--observer-poles, or --spr-observer FAST for n-1 poles at -alpha plus one at -FAST, "
                    "which makes H(s)L(s) SPR by construction) with python-control, and write a design "
                    "that takes every other field from BASE. The written K0 is in the realisable convention. "
                    "With compensation on the tracking error follows A0 - B (K + P0 K0)^T, not A1 (docs/checks.md, "
                    "'Effective tracking poles'): both sets are printed, and --effective places that one instead.")
    pl.add_argument("base", help="design file to take the other fields from (e.g. design/trolley.json)")
    pl.add_argument("--poles", nargs="+", required=True, metavar="P",
                    help="n poles of A1, e.g. -20 -50 or -3+4j -3-4j")
    grp = pl.add_mutually_exclusive_group(required=True)
    grp.add_argument("--observer-poles", nargs="+", metavar="P", help="n poles of A2")
    grp.add_argument("--spr-observer", type=options.positive_number, metavar="FAST",
                     help="observer poles: n-1 at -alpha and one at -FAST")
    pl.add_argument("--effective", action="store_true",
                    help="--poles are the effective tracking poles, the eigenvalues of A0 - B (K + P0 K0)^T: K "
                         "solves the nonlinear problem K + P0(K) K0 = gain of those poles (not solvable for every "
                         "target: slow poles are refused, exit 2)")
    pl.add_argument("--alpha", type=str, default=None, help="alpha of L(s) = (s+alpha)^(n-1) (default: BASE's)")
    pl.add_argument("--lambda", type=str, default=None, dest="lam", metavar="LAMBDA",
                    help="H-infinity parameter lambda > 0 (default: BASE's)")
    pl.add_argument("--gamma", nargs="+", default=None, metavar="G",
                    help="the two adaptation gains gamma1 gamma2 > 0, e.g. 1 2 or 1,2 (default: BASE's)")
    pl.add_argument("--name", default=None, help="design name (default: BASE's name + '-placed')")
    pl.add_argument("-o", "--output", required=True,
                    help="design file to write (atomically; never over BASE; an existing file only with --force)")
    options.add_force(pl, "an existing --output file")
    # let "-2+1j" and "-1e3" be values, not options (argparse only knows plain negative numbers)
    pl._negative_number_matcher = _POLE
    pl.set_defaults(func=place_handler)

    va = sub.add_parser("validate", help="validate a design file and show how K0 is read",
                        description="Validate a design (schema, dimensions, values) and print its gains; "
                                    "a paper-convention K0 is shown with its realisable conversion.")
    va.add_argument("design")
    va.add_argument("--json", action="store_true")
    va.set_defaults(func=validate_handler)


#: Field names of :func:`fuzzyhinf.placement.place_design`'s errors and the options that give them.
_OPTION_OF = {"poles": "--poles", "observer_poles": "--observer-poles", "alpha": "--alpha",
              "lambda": "--lambda", "gamma": "--gamma"}


def place_handler(args: argparse.Namespace) -> int:
    """Run ``design place``: check the output, place K and K0, write the design (0; bad input: DesignError or OptionError)."""
    from ..placement import place_design

    base = load_design(args.base)
    if base.is_baseline:
        from ..design import DesignError
        raise DesignError("controller.kind", base.kind, "a design of a fuzzy controller (ohinf, oiaftsfc) as the "
                          "base: design place writes K, K0, α, λ and γ; a baseline's own design is "
                          "fuzzyhinf.baseline_design (docs/baselines.md)")
    check_output_file(args.output, "--output", inputs=[args.base], force=args.force)
    args.poles = _poles(args.poles)
    if args.observer_poles is not None:
        args.observer_poles = _poles(args.observer_poles)
    gamma = None if args.gamma is None else _poles(args.gamma)
    try:
        design = place_design(base, args.poles, args.observer_poles, spr_observer=args.spr_observer,
                              alpha=args.alpha, lam=args.lam, gamma=gamma, name=args.name, source=args.base,
                              effective=args.effective)
    except OptionError as err:  # the library names its arguments; the command line names its options
        if err.field not in _OPTION_OF:
            raise
        raise OptionError(_OPTION_OF[err.field], err.value, err.expected) from None
    path = save_design(design, args.output)
    print(f"wrote {path}: K = {_list(design.K)}, K0 = {_list(design.observer_gain)} "
          f"(realisable), alpha = {number_text(design.alpha)}")
    print(_tracking_poles(design))
    return 0


def _tracking_poles(design) -> str:
    """The placed (A1) and the effective (A0 - B (K + P0 K0)^T) tracking poles of a placed design."""
    import numpy as np

    from ..checks import effective_poles
    from ..formatting import eigenvalues_text as format_poles
    from ..linear import state_feedback_matrix

    placed = format_poles(np.linalg.eigvals(state_feedback_matrix(design.K)))
    gain, effective = effective_poles(design)
    if effective is None:
        return f"  tracking poles: placed (A1) {placed}; effective the same (no compensation term)"
    return (f"  tracking poles: placed (A1) {placed}; effective (A0 - B (K + P0 K0)^T) {format_poles(effective)}, "
            f"P0 K0 = ({', '.join(f'{g:.6g}' for g in gain)})")


def validate_handler(args: argparse.Namespace) -> int:
    from ..formatting import value_text
    from ..kinds import kind_facts
    from ..plants import check_order, get_plant
    d = load_design(args.design)
    plant = get_plant(d.plant_model, d.plant_params)  # a registered model, parameters it accepts
    check_order(d.plant_model, (plant.n, plant.m), d.n, d.m)
    info = {
        "design": d.name, "valid": True, "n": d.n, "m": d.m, "kind": d.kind, "plant": d.plant_model,
        "rules": d.rules, "observer_form": d.observer_form, "convention": d.observer_convention,
        "K": [to_json_number(k) for k in d.K],
        "K0_written": [to_json_number(k) for k in d.K0_written],
        "K0_realizable": [to_json_number(k) for k in d.observer_gain],
        "steps": d.steps, "fuzzy_type": d.fuzzy_type,
    }
    if d.interval_type2:
        info.update(type_reduction=d.type_reduction, bmm_weight=d.bmm_weight)
    facts = kind_facts(d.kind)
    info.update(knows=facts.knows, realisable=facts.realisable)
    if d.is_baseline:
        info["controller"] = d.document["controller"]
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        if d.is_baseline:
            print(f"{args.design}: valid design '{d.name}' (n = {d.n}, m = {d.m}, plant '{d.plant_model}', "
                  f"{d.steps} RK4 steps)")
            print(f"  controller: {facts.sentence()}")
            for key, value in d.document["controller"].items():
                items = value.items() if isinstance(value, dict) else [(None, value)]
                for sub, item in items if key != "kind" else ():
                    print(f"  {key}{'.' + sub if sub else ''} = {value_text(item)}")
            return 0
        print(f"{args.design}: valid design '{d.name}' (n = {d.n}, m = {d.m}, {d.kind}, plant '{d.plant_model}', "
              f"{d.rules} rules, {d.steps} RK4 steps)")
        print(f"  K  = {_list(d.K)}")
        if d.observer_convention == "paper":
            print(f"  K0 = {_list(d.K0_written)} (paper convention) -> realisable K0' = {_list(d.observer_gain)}")
        else:
            print(f"  K0 = {_list(d.observer_gain)} (realisable convention)")
        if d.interval_type2:
            reducer = "Nie–Tan" if d.type_reduction == "nie_tan" else f"BMM, η = {number_text(d.bmm_weight)}"
            kinds = sorted({fi.fou.kind for fi in d.fuzzy_inputs + (d.g_inputs or ())})
            print(f"  fuzzy: interval type-2 ({reducer} type reduction; footprint of uncertainty in the "
                  f"{' and the '.join(kinds)})")
    return 0


def _list(values) -> str:
    """``[a, b, c]`` with every number a decimal (never ``'p/q'``)."""
    return "[" + ", ".join(number_text(v) for v in values) + "]"
