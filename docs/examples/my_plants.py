"""A plant of your own, registered from Python: the elastic link of docs/own-plant.md.

Load it before the verb: ``fuzzyhinf --plugin docs/examples/my_plants.py simulate
docs/examples/elastic_link_registered.json``, or ``import`` it in a notebook.  The design selects
it with ``"plant": {"model": "elastic_link", "params": {...}}``.
"""
import casadi as ca

from fuzzyhinf.plants import Plant, register_plant

#: Parameters and their defaults: J kg·m² link inertia, mgl N·m gravity torque, b N·m·s/rad link
#: friction, k N·m/rad spring and c N·m·s/rad damper between motor and link.
DEFAULTS = {"J": 0.5, "mgl": 2.0, "b": 0.1, "k": 20.0, "c": 5.0}


def elastic_link(params):
    """J x1'' = -mgl sin(x1) - b x1' + k (u - x1) + c (u' - x1'): n = 2, m = 1, g = c/J."""
    p = dict(params)
    return Plant(
        name="elastic_link", n=2, m=1, params=p,
        # f(x, ū) and g(x, ū) of x2' = f + g u' + d, with x = (x1, x2) and ū = (u,)
        f=lambda x, ubar: (-p["mgl"] * ca.sin(x[0]) - (p["b"] + p["c"]) * x[1] + p["k"] * (ubar[0] - x[0])) / p["J"],
        g=lambda x, ubar: p["c"] / p["J"] + 0 * x[0],
    )


# replace=True: a notebook or a test may load the plugin twice in one process
register_plant("elastic_link", elastic_link, defaults=DEFAULTS, replace=True)
