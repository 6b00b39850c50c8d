"""``fuzzyhinf design place|validate ...``: write and inspect design files."""
from __future__ import annotations

import argparse
import json
import re

from ..design import DesignError, load_design, save_design, to_json_number
from ..files import check_output_file
from . import options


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
                    "that takes every other field from BASE. The written K0 is in the realisable convention.")
    pl.add_argument("base", help="design file to take the other fields from (e.g. design/trolley.json)")
    pl.add_argument("--poles", nargs="+", required=True, metavar="P",
                    help="n poles of A1, e.g. -20 -50 or -3+4j -3-4j")
    grp = pl.add_mutually_exclusive_group(required=True)
    grp.add_argument("--observer-poles", nargs="+", metavar="P", help="n poles of A2")
    grp.add_argument("--spr-observer", type=options.positive_number, metavar="FAST",
                     help="observer poles: n-1 at -alpha and one at -FAST")
    pl.add_argument("--alpha", type=str, default=None, help="alpha of L(s) = (s+alpha)^(n-1) (default: BASE's)")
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


def _alpha(args, base):
    """alpha of L(s): ``--alpha`` (checked: a number > 0) or the base design's."""
    from ..exact import as_rational

    if args.alpha is None:
        return base.alpha
    try:
        alpha = as_rational(args.alpha, "--alpha")
    except ValueError:
        raise DesignError("--alpha", args.alpha, "a number > 0") from None
    if alpha <= 0:
        raise DesignError("--alpha", args.alpha, "a number > 0")
    return alpha


def _gains(args, n: int, alpha) -> tuple:
    """``(K, K0)`` placed from ``--poles`` and ``--observer-poles`` / ``--spr-observer``; errors name the option."""
    from ..placement import feedback_gain, observer_gain, spr_observer_poles

    if len(args.poles) != n:
        raise DesignError("--poles", args.poles, f"{n} poles (the plant order n of {args.base})")
    try:
        K = feedback_gain(args.poles)
    except ValueError as exc:
        raise DesignError("--poles", args.poles, str(exc)) from None
    if args.observer_poles is None:  # --spr-observer is > 0 (its option type), alpha > 0 (the design's or checked)
        return K, observer_gain(spr_observer_poles(float(alpha), n, args.spr_observer))
    if len(args.observer_poles) != n:
        raise DesignError("--observer-poles", args.observer_poles, f"{n} poles (the plant order n)")
    try:
        return K, observer_gain(args.observer_poles)
    except ValueError as exc:
        raise DesignError("--observer-poles", args.observer_poles, str(exc)) from None


def place_handler(args: argparse.Namespace) -> int:
    """Run ``design place``: check the output, place K and K0, write the design (0; bad input: DesignError)."""
    base = load_design(args.base)
    check_output_file(args.output, "--output", inputs=[args.base], force=args.force)
    args.poles = _poles(args.poles)
    if args.observer_poles is not None:
        args.observer_poles = _poles(args.observer_poles)
    alpha = _alpha(args, base)
    K, K0 = _gains(args, base.n, alpha)
    obs = (" ".join(args.observer_poles) if args.observer_poles is not None
           else f"n-1 at -alpha, one at -{args.spr_observer:g}")
    changes = {
        "name": args.name or f"{base.name}-placed",
        "description": f"Placed by 'fuzzyhinf design place' from {args.base}: poles of A1 {' '.join(args.poles)}; "
                       f"observer poles {obs}.",
        "controller": {"K": [to_json_number(k) for k in K], "K0": [to_json_number(k) for k in K0],
                       "observer_convention": "realizable", "alpha": to_json_number(alpha)},
    }
    design = base.with_changes(changes)
    path = save_design(design, args.output)
    print(f"wrote {path}: K = {list(changes['controller']['K'])}, K0 = {list(changes['controller']['K0'])} "
          f"(realisable), alpha = {changes['controller']['alpha']}")
    return 0


def validate_handler(args: argparse.Namespace) -> int:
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
        "steps": d.steps,
    }
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print(f"{args.design}: valid design '{d.name}' (n = {d.n}, m = {d.m}, {d.kind}, plant '{d.plant_model}', "
              f"{d.rules} rules, {d.steps} RK4 steps)")
        print(f"  K  = {info['K']}")
        if d.observer_convention == "paper":
            print(f"  K0 = {info['K0_written']} (paper convention) -> realisable K0' = {info['K0_realizable']}")
        else:
            print(f"  K0 = {info['K0_realizable']} (realisable convention)")
    return 0
