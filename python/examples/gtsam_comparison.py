"""Solve the same pose graph with diptych and with GTSAM's Python package,
and print both costs and solve times.

    python gtsam_comparison.py [dataset]     # default m3500

The graph (an embedded name or a file) is loaded by diptych and written to
a temporary g2o file, which GTSAM reads with ``gtsam.readG2o``, so both
solve the same problem from the same values. GTSAM runs its
``LevenbergMarquardtOptimizer`` with default parameters, the first pose
anchored by a prior (sigma 1e-3) that is left out of its reported cost;
diptych runs its LM (GTSAM's defaults) with the first pose held fixed. Costs
are ``0.5 sum r^T Omega r`` over the file's edges for both. Without GTSAM
installed (``pip install gtsam``) only diptych's line is printed.
"""

import sys
import tempfile
import time
from pathlib import Path

import diptych


def solve_with_gtsam(path, spatial):
    import gtsam

    graph, initial = gtsam.readG2o(str(path), spatial)
    anchored = gtsam.NonlinearFactorGraph(graph)
    first = min(initial.keys())
    if spatial:
        prior = gtsam.PriorFactorPose3(
            first, initial.atPose3(first), gtsam.noiseModel.Isotropic.Sigma(6, 1e-3)
        )
    else:
        prior = gtsam.PriorFactorPose2(
            first, initial.atPose2(first), gtsam.noiseModel.Isotropic.Sigma(3, 1e-3)
        )
    anchored.add(prior)
    optimizer = gtsam.LevenbergMarquardtOptimizer(
        anchored, initial, gtsam.LevenbergMarquardtParams()
    )
    start = time.perf_counter()
    result = optimizer.optimize()
    seconds = time.perf_counter() - start
    return graph.error(result), optimizer.iterations(), seconds


def main():
    name = sys.argv[1] if len(sys.argv) > 1 else "m3500"
    graph = diptych.datasets.load(name)
    start = time.perf_counter()
    result = diptych.optimize(graph, "lm")
    wall = time.perf_counter() - start
    print(
        f"diptych LM: cost {result.cost:.9f} in {result.iterations} iterations, "
        f"solve {result.timings['solve_s']:.3f} s ({wall:.3f} s with the Python call)"
    )
    spatial = len(graph.values.array("pose3")[0]) > 0
    try:
        import gtsam  # noqa: F401
    except ImportError:
        print("GTSAM: not installed (pip install gtsam)")
        return
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{name.replace('/', '_')}.g2o"
        diptych.datasets.write_g2o(graph, path)
        cost, iterations, seconds = solve_with_gtsam(path, spatial)
    print(f"GTSAM LM:   cost {cost:.9f} in {iterations} iterations, solve {seconds:.3f} s")


if __name__ == "__main__":
    main()
