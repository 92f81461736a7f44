"""The evaluator's metrics on numpy arrays, results as plain dicts (ready
for ``pandas.DataFrame``): absolute trajectory error after alignment
(:func:`ate`), relative pose error (:func:`rpe`), map error after a gated
optimal assignment (:func:`map_error`), pose NEES (:func:`nees`)."""

from ._diptych import ate, map_error, nees, rpe

__all__ = ["ate", "map_error", "nees", "rpe"]
