"""Long calls release the GIL: another Python thread runs while one solves."""

import diptych
from conftest import assert_runs_beside


def test_another_thread_runs_while_a_solve_runs():
    graph = diptych.datasets.load("sphere2500")
    assert_runs_beside(lambda: diptych.optimize(graph))
