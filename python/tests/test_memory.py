"""No memory growth over many calls: the resident set after a warm-up
stays put while the same work is repeated."""

import gc

import diptych


def resident_bytes():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError("no VmRSS")


def growth(work, warmup=20, calls=400):
    for _ in range(warmup):
        work()
    gc.collect()
    before = resident_bytes()
    for _ in range(calls):
        work()
    gc.collect()
    return resident_bytes() - before


def test_optimize_and_marginals_do_not_leak():
    graph = diptych.datasets.load("pose2example")

    def work():
        result = diptych.optimize(graph)
        result.marginals()
        result.values.array("pose2")

    assert growth(work) < 4 * 2**20


def test_python_factors_and_isam2_do_not_leak():
    noise = diptych.Noise.sigmas([0.1, 0.1, 0.05])
    z = diptych.Pose2(1.0, 0.0, 0.1)

    def work():
        graph = diptych.Graph()
        graph.insert("x0", diptych.Pose2())
        graph.insert("x1", diptych.Pose2(0.8, 0.2, 0.0))
        graph.add(diptych.Factor.prior("x0", diptych.Pose2(), noise))
        graph.add(diptych.CustomFactor(["x0", "x1"], lambda v: z.local(v[0].between(v[1])), noise))
        diptych.optimize(graph)
        isam = diptych.Isam2()
        isam.update([diptych.Factor.prior("x0", diptych.Pose2(), noise)],
                     diptych.Values({"x0": diptych.Pose2()}))
        isam.estimate()

    assert growth(work) < 4 * 2**20


def test_loading_a_large_graph_repeatedly_does_not_leak():
    def work():
        diptych.datasets.load("m3500").factor_arrays("between2")

    assert growth(work, warmup=3, calls=30) < 8 * 2**20
