"""The overhead of a Python call of `diptych.optimize` over the command
line's `solve_s` on the same graph: both run LM from the file's values,
alternately, `repeats` times each; medians.

    python call_overhead.py PATH/TO/diptych [repeats] [dataset ...]

For each dataset it prints the command line's `solve_s`, the Python
result's `timings["solve_s"]` (the same solver, timed the same way), and
the wall time of the Python call itself (argument conversion, GIL release,
building the problem from the graph, the solve, and the result object),
with the call's overhead relative to the command line's `solve_s`.
"""

import json
import statistics
import subprocess
import sys
import time

import diptych


def main():
    cli = sys.argv[1]
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    names = sys.argv[3:] or ["m3500", "sphere2500"]
    for name in names:
        graph = diptych.datasets.load(name)
        cli_solve, py_solve, py_call = [], [], []
        for _ in range(repeats):
            out = subprocess.run(
                [cli, "optimize", name, "--init", "file", "--json", "--quiet"],
                check=True,
                capture_output=True,
                text=True,
            ).stdout
            cli_solve.append(json.loads(out)["solve_s"])
            start = time.perf_counter()
            result = diptych.optimize(graph, "lm", init="file")
            py_call.append(time.perf_counter() - start)
            py_solve.append(result.timings["solve_s"])
        c, s, w = (statistics.median(x) for x in (cli_solve, py_solve, py_call))
        print(
            f"{name}: CLI solve_s {c:.4f} s; Python solve_s {s:.4f} s; "
            f"Python call {w:.4f} s ({100 * (w / c - 1):+.1f}% over the CLI's solve_s); "
            f"cost {result.cost:.9f}"
        )


if __name__ == "__main__":
    main()
