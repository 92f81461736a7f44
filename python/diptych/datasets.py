"""Datasets: pose graphs (g2o, TORO, iSAM, GTSAM's Victoria Park, TUM) and
step streams (raw Victoria Park, UTIAS MRCLAM, diptych stream JSON, the
seeded simulator), from files, directories or the embedded names.

>>> from diptych import datasets
>>> [d["name"] for d in datasets.names()][:3]  # doctest: +SKIP
"""

from ._diptych import (
    embedded_names as _embedded_names,
    load,
    load_stream,
    read_graph,
    read_graph_str,
    simulate,
    write_graph,
)


def names() -> list:
    """The embedded datasets: dicts with ``name``, ``kind`` (``graph``,
    ``stream`` or ``laser log``) and ``description``."""
    return _embedded_names()


def read_g2o(path, **options):
    """Reads a g2o file (``options`` as for :func:`read_graph`)."""
    return read_graph(path, "g2o", **options)


def write_g2o(graph, path) -> None:
    """Writes ``graph`` as a g2o file, whole or not at all."""
    write_graph(graph, path, "g2o")


__all__ = [
    "load",
    "load_stream",
    "names",
    "read_g2o",
    "read_graph",
    "read_graph_str",
    "simulate",
    "write_g2o",
    "write_graph",
]
