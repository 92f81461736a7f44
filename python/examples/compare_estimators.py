"""The side-by-side comparison of the README's demo, from Python: every
estimator on the simulated loop world, 4 runs, seed 1; the table, then the
trajectories of one run of each filter over the truth (with matplotlib, if
installed, written to compare.png).

    python compare_estimators.py
"""

import numpy as np

import diptych

# The README's table: the comparison runner, as `cargo run --release` runs it.
result = diptych.compare("sim:loop", runs=4, seed=1)
print(result["table"])
rows = [
    {"estimator": s["estimator"], **{k: s["mean"].get(k) for k in ("ate_rmse_m", "map_rmse_m")}}
    for s in result["metrics"]["summaries"]
]
print(rows)  # pandas.DataFrame(rows) gives the same as a data frame

# One run of each filter, step by step, scored with the metrics.
stream = diptych.datasets.simulate("loop", seed=1, clutter_rate=0.0)
truth = np.array([p["translation"] for p in stream.truth()["poses"]])
paths = {}
for kind in ("isam2", "fastslam2", "ekf"):
    f = diptych.Filter(kind, stream, particles=100, seed=1)
    f.run()
    paths[kind] = f.estimate()["trajectory"]
    ate = diptych.metrics.ate(paths[kind][:, :2], truth)
    print(f"{kind:10s} ATE {ate['rmse']:.3f} m")

try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print("matplotlib not installed: no figure")
else:
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(truth[:, 0], truth[:, 1], "k-", lw=2, label="truth")
    for kind, path in paths.items():
        ax.plot(path[:, 0], path[:, 1], lw=1, label=kind)
    ax.set_aspect("equal")
    ax.legend()
    fig.savefig("compare.png", dpi=120)
    print("wrote compare.png")
