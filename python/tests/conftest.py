"""Shared helpers of the diptych pytest suite."""

import math

import pytest


def assert_relative(value, expected, tol, what):
    """Asserts |value - expected| <= tol * |expected|."""
    assert math.isfinite(value), f"{what}: {value}"
    assert abs(value - expected) <= tol * abs(expected), (
        f"{what}: {value!r} against {expected!r} (relative {tol})"
    )


@pytest.fixture(scope="session")
def m3500():
    import diptych

    return diptych.datasets.load("m3500")
