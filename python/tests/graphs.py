"""Graph helpers of the tests: built-in factors from a graph's factor
dicts, and the incremental order of a pose graph."""

import diptych


def builtin_factor(d, kernel=None):
    """The built-in Factor of a between2/between3/prior factor dict."""
    noise = diptych.Noise.information(d["information"])
    if d["kind"] in ("between2", "between3"):
        return diptych.Factor.between(*d["keys"], d["measurement"], noise, kernel=kernel)
    if d["kind"] in ("prior2", "prior3"):
        return diptych.Factor.prior(d["keys"][0], d["measurement"], noise, kernel=kernel)
    raise ValueError(d["kind"])


def between_residual(z):
    """The between residual Log(z^-1 a^-1 b) of a Python factor."""

    def residual(values):
        a, b = values
        return z.local(a.between(b))

    return residual


def custom_between(d, kernel=None):
    """A CustomFactor with numerical Jacobians equal to a between factor dict."""
    return diptych.CustomFactor(
        d["keys"],
        between_residual(d["measurement"]),
        diptych.Noise.information(d["information"]),
        kernel=kernel,
    )


def incremental_order(graph):
    """[(key, initial value, [factor dicts])]: each pose in index order with
    the factors whose newest pose it is."""
    by_last = {}
    for d in graph.factors():
        last = max(int(k[1:]) for k in d["keys"])
        by_last.setdefault(last, []).append(d)
    values = graph.values
    return [(k, values[k], by_last.get(int(k[1:]), [])) for k in values.keys()]
