"""Benchmark the solver schemes on the built-in paper case; writes benchmark.json.

For each scheme: compile time (first call less the second) and wall time of the whole 9.475 s
paper run, timed on its second call (one process pinned to one core), microseconds per step, steps taken; windows per second for batches of 1, 32 and
128 Mach-5 windows (0.2 s each at 1700 m/s, different track seeds) spread over both cores (one
pinned process per core, half the batch each); and accuracy: the ensemble-mean RMS front a_y
over 32 seeds with its standard error, against RK4 at dt = 1e-6 s on the same seeds.
Runs whose projected cost exceeds --budget-s are skipped and recorded as such.

    python -m experiments.benchmark [--out DIR] [--schemes rk4 symplectic_euler tsit5 kvaerno5]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import time
from pathlib import Path

SCHEMES = ("rk4", "symplectic_euler", "tsit5", "kvaerno3", "kvaerno5")
BATCHES = (1, 32, 128)
ACCURACY_SEEDS = 32


def make_scheme(name):
    import diffrax

    from jaxsled import solve

    return {
        "rk4": lambda: solve.rk4(1e-5),
        "symplectic_euler": lambda: solve.symplectic_euler(5e-6),
        "tsit5": lambda: solve.adaptive(diffrax.Tsit5(), rtol=1e-6, atol=1e-9, dtmax_s=2e-5),
        "kvaerno3": lambda: solve.implicit(diffrax.Kvaerno3(), rtol=1e-6, atol=1e-9, dtmax_s=2e-5),
        "kvaerno5": lambda: solve.implicit(diffrax.Kvaerno5(), rtol=1e-6, atol=1e-9, dtmax_s=2e-5),
        "reference": lambda: solve.rk4(1e-6),
    }[name]()


def _worker(core, task, queue):
    os.sched_setaffinity(0, {core})
    import numpy as np

    import jaxsled
    from jaxsled import montecarlo as mc
    from jaxsled import runtime

    case = jaxsled.load_case("dang2022")
    scheme = make_scheme(task["scheme"])
    if task["kind"] == "full":
        t = time.perf_counter()
        sol = jaxsled.simulate(case, scheme=scheme)  # compile (max_steps sizes the saved steps) and first run
        first = time.perf_counter() - t
        t = time.perf_counter()
        sol = jaxsled.simulate(case, scheme=scheme)
        wall = time.perf_counter() - t
        steps = int(sol.num_steps)
        queue.put(dict(core=core, compile_s=first - wall, first_call_s=first, wall_s=wall, steps=steps, us_per_step=wall / steps * 1e6,
                       max_velocity_m_s=float(np.max(np.asarray(sol.ys)[:, 1])), runtime=runtime.describe()))
        return
    seeds = task["seeds"]
    w = mc.Window()
    tracks = mc.window_tracks(case, w, seeds)
    t = time.perf_counter()
    mc.window_rms_g(case, w, seeds, scheme=scheme, tracks=tracks)
    first = time.perf_counter() - t
    t = time.perf_counter()
    rms = mc.window_rms_g(case, w, seeds, scheme=scheme, tracks=tracks)
    steady = time.perf_counter() - t
    queue.put(dict(core=core, first_call_s=first, steady_s=steady, rms_g=[float(r) for r in rms]))


def run_parallel(tasks):
    """Run tasks concurrently, task k pinned to core k; returns their results in order."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    cores = sorted(os.sched_getaffinity(0))
    procs = [ctx.Process(target=_worker, args=(cores[k % len(cores)], t, queue)) for k, t in enumerate(tasks)]
    for p in procs:
        p.start()
    results = [queue.get() for _ in procs]
    for p in procs:
        p.join()
        if p.exitcode != 0:
            raise RuntimeError(f"benchmark worker exited with {p.exitcode}")
    return sorted(results, key=lambda r: r["core"])


def windows(scheme, batch, n_cores):
    seeds = list(range(batch))
    parts = [seeds[k::n_cores] for k in range(n_cores)] if batch >= n_cores else [seeds]
    res = run_parallel([dict(kind="windows", scheme=scheme, seeds=p) for p in parts])
    steady = max(r["steady_s"] for r in res)
    rms = [None] * batch
    for p, r in zip(parts, res):
        for s, v in zip(p, r["rms_g"]):
            rms[s] = v
    return dict(batch=batch, processes=len(parts), compile_plus_first_s=max(r["first_call_s"] for r in res),
                steady_s=steady, windows_per_s=batch / steady), rms


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("out/benchmark"))
    p.add_argument("--schemes", nargs="+", default=list(SCHEMES), choices=SCHEMES)
    p.add_argument("--budget-s", type=float, default=120.0, help="skip runs projected to take longer (default 120)")
    a = p.parse_args(argv)
    import numpy as np

    a.out.mkdir(parents=True, exist_ok=True)
    n_cores = len(os.sched_getaffinity(0))
    record = dict(machine=dict(platform=platform.platform(), processor=platform.processor(), cores=n_cores,
                               threads="one process per core, each pinned with sched_setaffinity; "
                                       "XLA default flags; one CPU device per process"),
                  window=dict(t_s=9.2, vx_m_s=1700.0, duration_s=0.2, settle_s=0.02), schemes={})
    print(f"[benchmark] {n_cores} cores; reference RK4 dt=1e-6 s on {ACCURACY_SEEDS} seeds", flush=True)
    ref_stats, ref_rms = windows("reference", ACCURACY_SEEDS, n_cores)
    record["reference"] = dict(scheme="rk4(dt=1e-06)", **ref_stats)
    ref_rms = np.array(ref_rms)
    for name in a.schemes:
        entry = {"scheme": make_scheme(name).name}
        print(f"[benchmark] {name}: windows", flush=True)
        entry["windows"] = []
        rms32 = None
        for batch in BATCHES:
            if entry["windows"]:
                last = entry["windows"][-1]
                projected = last["steady_s"] * batch / last["batch"] * 1.2
                if projected > a.budget_s:
                    entry["windows"].append(dict(batch=batch, skipped=f"projected {projected:.0f} s > budget"))
                    continue
            stats, rms = windows(name, batch, n_cores)
            entry["windows"].append(stats)
            print(f"[benchmark]   batch {batch}: {stats['windows_per_s']:.1f} windows/s", flush=True)
            if batch == ACCURACY_SEEDS:
                rms32 = np.array(rms)
        if rms32 is not None:
            d = rms32 - ref_rms
            mean, ref_mean = float(rms32.mean()), float(ref_rms.mean())
            se_d = float(d.std(ddof=1) / np.sqrt(d.size))
            entry["accuracy"] = dict(seeds=int(d.size), mean_rms_g=mean, se_g=float(rms32.std(ddof=1) / np.sqrt(d.size)),
                                     reference_mean_rms_g=ref_mean,
                                     reference_se_g=float(ref_rms.std(ddof=1) / np.sqrt(d.size)),
                                     relative_difference=(mean - ref_mean) / ref_mean, paired_difference_se_g=se_d,
                                     difference_in_se=(mean - ref_mean) / se_d,
                                     meets_target=bool(abs(mean - ref_mean) / ref_mean <= 0.03
                                                       and abs(mean - ref_mean) <= 2 * se_d))
        one = entry["windows"][0]
        projected_full = 2 * one["steady_s"] * 9.475 / 0.2 * 1.2  # run twice: compile, then timed
        if projected_full > a.budget_s:
            entry["full_run"] = dict(skipped=f"projected {projected_full:.0f} s > budget from the batch-1 window")
        else:
            print(f"[benchmark] {name}: whole paper run", flush=True)
            entry["full_run"] = run_parallel([dict(kind="full", scheme=name)])[0]
            print(f"[benchmark]   {entry['full_run']['wall_s']:.2f} s, {entry['full_run']['us_per_step']:.2f} us/step",
                  flush=True)
        record["schemes"][name] = entry
        (a.out / "benchmark.json").write_text(json.dumps(record, indent=2) + "\n")
    print(f"[benchmark] wrote {a.out / 'benchmark.json'}", flush=True)


if __name__ == "__main__":
    main()
