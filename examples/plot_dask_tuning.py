"""
Tuning on a Dask cluster
========================

``aq.tune`` (and ``aq.montecarlo``) take a Dask scheduler address, ``dask=ADDRESS``, and run
their chunks of flights on that cluster's workers instead of this process (the optional extra
``pip install "adaptquad[dask]"``; the workers need adaptquad installed). Here the cluster is
a ``LocalCluster`` of two worker processes started by the script; with a real cluster its
scheduler's address (``"tcp://scheduler-host:8786"``) goes in the same place. The tuning is
seeded (``tuning.seed``), so the cluster's result equals the local run's, bit for bit.
"""

import os
import time

import matplotlib.pyplot as plt

import adaptquad as aq
from adaptquad.robust import describe  # gains and design choices as readable text

QUICK = os.environ.get("ADAPTQUAD_EXAMPLE_QUICK") == "1"  # tests and docs: a tiny budget
small = {"tuning.budget": 600, "tuning.samples": 8, "tuning.rescore_top": 4,
         "tuning.rescore_samples": 16, "tuning.validation_samples": 64,
         "tuning.validate_top": 2, "simulation.duration_s": 6.0} if QUICK else {
    "tuning.budget": 6000, "tuning.samples": 16, "tuning.rescore_top": 8,
    "tuning.rescore_samples": 64, "tuning.validation_samples": 300, "tuning.validate_top": 3}
sc = aq.load_scenario("sim3-uncertain", small)

# %%
# The cluster's worker processes are started anew and may import this script: the guard
# keeps them from starting clusters of their own (sphinx-gallery runs the script as __main__).
if __name__ == "__main__":
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        address = cluster.scheduler_address  # a real cluster: its scheduler's address
        t0 = time.perf_counter()
        on_dask = aq.tune(sc, dask=address)
        t_dask = time.perf_counter() - t0
    t0 = time.perf_counter()
    local = aq.tune(sc)  # this process, the kernel on every core
    t_local = time.perf_counter() - t0
    same = on_dask == local  # all of result.json: history, validation, chosen gains
    print(f"Dask: {t_dask:.1f} s, local: {t_local:.1f} s, {on_dask['flights_used']} flights")
    print(f"chosen ({on_dask['chosen_label']}): {describe(on_dask['best_gains'])}")
    print(f"RESULT same={same} best_cost={on_dask['best_cost']!r}")

    fig = aq.plots.plot_tuning_history({"Dask": on_dask["history"], "local": local["history"]},
                                       title="the same search on both (the lines coincide)",
                                       fig=plt.figure(figsize=(7, 4.5), layout="constrained"))
    fig.axes[0].lines[1].set_linestyle("--")  # local dashed over the Dask run's line
    plt.show()
