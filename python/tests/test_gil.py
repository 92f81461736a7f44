"""Long calls release the GIL: another Python thread runs while one solves."""

import threading
import time

import diptych


def test_another_thread_runs_while_a_solve_runs():
    graph = diptych.datasets.load("sphere2500")
    started = threading.Event()
    span = {}

    def solve():
        started.set()
        span["start"] = time.perf_counter()
        diptych.optimize(graph)
        span["end"] = time.perf_counter()

    worker = threading.Thread(target=solve)
    worker.start()
    started.wait()
    stamps = []
    while worker.is_alive():
        stamps.append(time.perf_counter())
        time.sleep(0.001)
    worker.join()
    # Had the solver held the GIL, this thread could not have run between
    # the start and the end of the call: no stamp would fall in its middle.
    length = span["end"] - span["start"]
    middle = [t for t in stamps if span["start"] + 0.25 * length < t < span["end"] - 0.25 * length]
    assert length > 0.05
    assert len(middle) >= 5
