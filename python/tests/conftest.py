"""Shared helpers of the diptych pytest suite."""

import math
import threading
import time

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


def assert_runs_beside(call, at_least_s=0.3):
    """Asserts that this thread runs while `call` runs in another one.

    The worker repeats `call` until its calls add up to `at_least_s`
    seconds, so the check does not hang on how fast one call is. Had the
    call held the GIL, this thread could not have run between the start
    and the end of any call: no stamp would fall in the middle half of one.
    """
    spans = []

    def work():
        total = 0.0
        while total < at_least_s:
            start = time.perf_counter()
            call()
            end = time.perf_counter()
            spans.append((start, end))
            total += end - start

    worker = threading.Thread(target=work)
    worker.start()
    stamps = []
    while worker.is_alive():
        stamps.append(time.perf_counter())
        time.sleep(0.001)
    worker.join()
    middle = [
        t
        for t in stamps
        for start, end in spans
        if start + 0.25 * (end - start) < t < end - 0.25 * (end - start)
    ]
    assert len(middle) >= 5, f"{len(middle)} stamps inside {len(spans)} calls"
