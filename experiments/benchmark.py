"""Benchmark the solver schemes on the built-in paper case; writes benchmark.json.

For each scheme: compile time (first call less the second) and wall time of the whole 9.475 s
paper run, timed on its second call (one process pinned to one core), microseconds per step, steps taken; windows per second for batches of 1, 32 and
128 Mach-5 windows (montecarlo.Window(): 0.2 s centred on 1700 m/s, different track seeds) spread over both cores (one
pinned process per core, half the batch each); and accuracy: the ensemble-mean RMS front a_y
over 32 seeds with its standard error, against RK4 at dt = 1e-6 s on the same seeds; the wear
surrogate's cost per speed point and for h(s) of a whole run, and the two-pass workflow against one
forward run; the Monte-Carlo evaluator (montecarlo.evaluate, 9 gaps x 32 tracks, one vmap per
core). Timings are medians of --repeats calls after a compile call.
Runs whose projected cost exceeds --budget-s are skipped and recorded as such.

    python -m experiments.benchmark [--out DIR] [--schemes rk4 symplectic_euler tsit5 kvaerno5]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import platform
import time
from pathlib import Path

from experiments import _cli

SCHEMES = ("rk4", "symplectic_euler", "tsit5", "kvaerno3", "kvaerno5")
BATCHES = (1, 32, 128)
ACCURACY_SEEDS = 32  # default; --accuracy-seeds takes one of BATCHES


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


def _timed(fn):
    """fn()'s result and its wall time [s]."""
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def _median_time(fn, n):
    """Median wall time [s] of n calls of fn after one untimed (compile) call."""
    import numpy as np

    fn()
    return float(np.median([_timed(fn)[1] for _ in range(n)]))


def _worker(core, task, queue):
    os.sched_setaffinity(0, {core})
    import numpy as np

    import jaxsled
    from jaxsled import montecarlo as mc
    from jaxsled import runtime

    runtime.enable_float64()
    case = jaxsled.load_case("dang2022")
    scheme = make_scheme(task["scheme"])
    repeats = task.get("repeats", 1)

    if task["kind"] == "grid":
        gaps = {"gap_m": np.linspace(1e-3, 3e-3, task["designs"])}
        w = mc.Window()
        tracks = mc.window_tracks(case, w, task["seeds"])
        _, first = _timed(lambda: mc.evaluate(case, gaps, task["seeds"], w, scheme, tracks))
        walls = [_timed(lambda: mc.evaluate(case, gaps, task["seeds"], w, scheme, tracks))[1] for _ in range(repeats)]
        queue.put(dict(core=core, first_call_s=first, steady_s=float(np.median(walls))))
        return
    if task["kind"] == "wear":
        queue.put(dict(core=core, **_wear_costs(case, scheme, repeats)))
        return
    if task["kind"] == "full":
        sol, first = _timed(lambda: jaxsled.simulate(case, scheme=scheme))  # compile and first run
        walls = [_timed(lambda: jaxsled.simulate(case, scheme=scheme))[1] for _ in range(repeats)]
        wall = float(np.median(walls))
        steps = int(sol.num_steps)
        queue.put(dict(core=core, compile_s=first - wall, first_call_s=first, wall_s=wall, wall_s_repeats=walls,
                       steps=steps, us_per_step=wall / steps * 1e6,
                       max_velocity_m_s=float(np.max(np.asarray(sol.ys)[:, 1])), runtime=runtime.describe()))
        return
    seeds = task["seeds"]
    w = mc.Window()
    tracks = mc.window_tracks(case, w, seeds)
    _, first = _timed(lambda: mc.window_rms_g(case, w, seeds, scheme=scheme, tracks=tracks))
    runs = [_timed(lambda: mc.window_rms_g(case, w, seeds, scheme=scheme, tracks=tracks)) for _ in range(repeats)]
    steady = float(np.median([r[1] for r in runs]))
    queue.put(dict(core=core, first_call_s=first, steady_s=steady, rms_g=[float(r) for r in runs[0][0]]))


def _wear_costs(case, scheme, repeats):
    """Cost of the wear surrogate (per speed point, h(s) of a whole run) and of the two-pass workflow."""
    import numpy as np

    import jaxsled
    from jaxsled import wear, workflow
    from jaxsled.case import DATA_DIR

    sur = wear.load_case_surrogate(DATA_DIR / "dang2022")
    quiet = lambda m: None  # noqa: E731

    sol = jaxsled.simulate(case, scheme=scheme)
    inputs = workflow.pass_one_inputs(sol, case, workflow.wear_speeds(case.loads.sound_speed_m_s))
    v, p, f = inputs["speeds_m_s"], inputs["rms_nonzero_pressure_MPa"] * 1e6, inputs["contact_fraction"]
    point = _median_time(lambda: np.asarray(wear.wear_rates(sur, v, p, f)), 20) / v.size
    h_run = _median_time(lambda: workflow.wear_from_pass_one(sol, inputs, sur), 5)
    forward = _median_time(lambda: jaxsled.simulate(case, scheme=scheme), repeats)
    two_pass = _median_time(lambda: workflow.run_two_pass(case, sur, scheme=scheme, log=quiet), repeats)
    return dict(surrogate_s_per_speed_point=point, surrogate_elements_per_point=sur.n_depth * sur.n_columns,
                wear_height_whole_run_s=h_run, forward_run_s=forward, two_pass_workflow_s=two_pass,
                two_pass_over_forward=two_pass / forward,
                note="medians after a compile call; the two-pass time is run_two_pass (two whole runs, pass-1 "
                     "statistics, friction fit, wear), without figures")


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


def windows(scheme, batch, n_cores, repeats=1):
    seeds = list(range(batch))
    parts = [seeds[k::n_cores] for k in range(n_cores)] if batch >= n_cores else [seeds]
    res = run_parallel([dict(kind="windows", scheme=scheme, seeds=p, repeats=repeats) for p in parts])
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
    p.add_argument("--repeats", type=int, default=3, help="timed repeats after the compile call; medians (default 3)")
    p.add_argument("--no-wear", action="store_true", help="skip the wear-surrogate and two-pass costs")
    p.add_argument("--accuracy-seeds", type=int, default=ACCURACY_SEEDS,
                   help="seeds of the accuracy comparison (default %(default)s); a number that is not one of the "
                        "window batches runs as an extra batch")
    a = p.parse_args(argv)
    import numpy as np

    a.out.mkdir(parents=True, exist_ok=True)
    n_cores = len(os.sched_getaffinity(0))
    from jaxsled.montecarlo import Window

    from jaxsled import records
    from jaxsled.case import case_folder

    _cli.start(devices=None)  # float64 here; each worker process sets its own threads and device
    prov = records.provenance(case_folder("dang2022"), "dang2022")
    w = Window()
    record = dict(machine=dict(platform=platform.platform(), processor=platform.processor(), cores=n_cores,
                               threads="one process per core, each pinned with sched_setaffinity; "
                                       "XLA default flags; one CPU device per process"),
                  window={k: getattr(w, k) for k in ("t_s", "vx_m_s", "duration_s", "settle_s")}, schemes={})
    print(f"[benchmark] {n_cores} cores; reference RK4 dt=1e-6 s on {a.accuracy_seeds} seeds", flush=True)
    ref_stats, ref_rms = windows("reference", a.accuracy_seeds, n_cores)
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
            stats, rms = windows(name, batch, n_cores, a.repeats)
            entry["windows"].append(stats)
            print(f"[benchmark]   batch {batch}: {stats['windows_per_s']:.1f} windows/s", flush=True)
            if batch == a.accuracy_seeds:
                rms32 = np.array(rms)
        if rms32 is None:
            print(f"[benchmark]   accuracy batch of {a.accuracy_seeds} seeds", flush=True)
            rms32 = np.array(windows(name, a.accuracy_seeds, n_cores)[1])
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
            entry["full_run"] = run_parallel([dict(kind="full", scheme=name, repeats=a.repeats)])[0]
            print(f"[benchmark]   {entry['full_run']['wall_s']:.2f} s, {entry['full_run']['us_per_step']:.2f} us/step",
                  flush=True)
        record["schemes"][name] = entry
        records.write_json(a.out / "benchmark.json", record, prov)
    print("[benchmark] Monte-Carlo evaluator: 9 gaps x 32 tracks (designs x tracks in one vmap per core)", flush=True)
    seeds = list(range(32))
    parts = [seeds[k::n_cores] for k in range(n_cores)]
    res = run_parallel([dict(kind="grid", scheme="symplectic_euler", seeds=p, designs=9, repeats=a.repeats)
                        for p in parts])
    steady = max(r["steady_s"] for r in res)
    record["montecarlo"] = dict(designs=9, tracks=32, processes=len(parts), steady_s=steady,
                                windows_per_s=9 * 32 / steady, compile_plus_first_s=max(r["first_call_s"] for r in res))
    print(f"[benchmark]   {record['montecarlo']['windows_per_s']:.1f} windows/s", flush=True)
    records.write_json(a.out / "benchmark.json", record, prov)
    if not a.no_wear:
        print("[benchmark] wear surrogate and two-pass workflow (default scheme)", flush=True)
        record["wear"] = run_parallel([dict(kind="wear", scheme="symplectic_euler", repeats=a.repeats)])[0]
        print(f"[benchmark]   {record['wear']['surrogate_s_per_speed_point'] * 1e3:.3f} ms per speed point; "
              f"two-pass / forward = {record['wear']['two_pass_over_forward']:.2f}", flush=True)
        records.write_json(a.out / "benchmark.json", record, prov)
    print(f"[benchmark] wrote {a.out / 'benchmark.json'}", flush=True)


if __name__ == "__main__":
    main()
