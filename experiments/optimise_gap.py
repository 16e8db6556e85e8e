"""Gap design on the built-in case: a Monte-Carlo sweep of the Mach-5 RMS against the gap, a
validation of the gradient estimator on it, and an optax optimisation from a start away from the
sweep's minimum.

1. Sweep: RMS front a_y over the Mach-5 window (montecarlo.Window: 0.2 s centred on 1700 m/s in
   the paper run, 0.02 s unscored settling) at --gaps gaps over 1.0-3.0 mm and --tracks
   track seeds, the same seeds at every gap; 90 % bootstrap interval of the minimum's location.
2. Validation: the estimator (default: central finite differences on common tracks) at every
   interior sweep gap against the sweep's central finite-difference slope (combined standard
   errors, sign where the slope is significant), on tracks independent of the sweep's
   (`validation`) and on the sweep's own tracks (`validation_common_tracks`).
3. Optimiser: optax Adam with clipping and box projection, from --start-mm, with progress per
   iteration, on fresh tracks at every iteration (seeds after the sweep's and the validation's, so
   its answer is independent of the sweep it is checked against); its cost is kept to at most half
   the sweep's, counted in simulated windows.

Writes optimise.json and figures (the sweep with its bands and the optimiser's path; objective and
design against iteration; the estimator against the finite-difference slopes) to --out; a run
first removes those of an earlier run. The sweep runs in chunks of --chunk-tracks seeds, each
stored in --out/chunks as it finishes (jaxsled.store): after Ctrl-C, --resume reuses the stored
chunks and gives the numbers of an uninterrupted run; without --resume the store is cleared first.
--cluster local:N evaluates the chunks on a Dask LocalCluster of N processes, --cluster
tcp://HOST:PORT on a running Dask scheduler's workers (the optional extra: pip install -e ".[cluster]").

    python -m experiments.optimise_gap [--out DIR] [--tracks N] [--quick] [--params gap_m [stiffness damping ...]]
                                       [--chunk-tracks N] [--resume] [--cluster local:N|tcp://HOST:PORT] [--quiet]
"""

from __future__ import annotations

import time

from experiments import _cli

PAPER_OPTIMUM_MM = 1.9  # Dang et al. (2022), Fig. 25: the minimum of seven gaps at Mach 5
OUTPUTS = ("optimise.json", "sweep.png", "iterations.png", "estimator_validation.png")


def main(argv=None):
    p = _cli.parser(__doc__, "out/optimise_gap", quick=False, quiet=True)
    p.add_argument("--tracks", type=int, default=None, help="track seeds in the sweep (default 64)")
    p.add_argument("--gaps", type=int, default=None, help="sweep gaps over 1.0-3.0 mm (default 9)")
    p.sized_defaults = dict(tracks=64, gaps=9)
    p.add_argument("--quick", action="store_true", help="a smoke test under a minute: 5 gaps, 4 tracks, short windows")
    p.add_argument("--params", nargs="+", default=["gap_m"], help="design variables (default gap_m); also "
                   "stiffness, damping, dmax_m, exponent, and per slipper, e.g. gap_m[0] gap_m[2]")
    p.add_argument("--estimator", default="finite_difference", choices=["finite_difference", "smoothed", "truncated"],
                   help="gradient estimator (default %(default)s: the lowest variance per cost of the unbiased "
                        "ones, docs/results.md)")
    p.add_argument("--start-mm", type=float, default=2.8, help="starting gap [mm] (default %(default)s)")
    p.add_argument("--iterations", type=int, default=12, help="optimiser iterations (default %(default)s)")
    p.add_argument("--seed", type=int, default=1000, help="first track seed (default %(default)s)")
    p.add_argument("--after-wear", action="store_true",
                   help="design after wear: every window's gap is g0 + h(s) at the window's place in the run "
                        "(pass 1 and the wear surrogate of the friction-and-wear workflow)")
    p.add_argument("--random-search", type=int, default=0, metavar="N",
                   help="also evaluate N uniform random designs on the optimiser's tracks and compare the best "
                        "with the optimiser's result (for several --params)")
    p.add_argument("--chunk-tracks", type=int, default=16, metavar="N",
                   help="track seeds per stored chunk of the sweep (default %(default)s)")
    p.add_argument("--resume", action="store_true",
                   help="reuse the sweep's chunks stored in --out/chunks by an interrupted run")
    p.add_argument("--cluster", default=None, metavar="ADDRESS",
                   help="evaluate the sweep's chunks on Dask: local:N (a LocalCluster of N worker processes) or "
                        "tcp://HOST:PORT (a running scheduler); default: in this process")
    a = p.parse_args(argv)
    a.tracks, a.gaps = _cli.sized(p, a, "tracks", 4), _cli.sized(p, a, "gaps", 5)
    _cli.check(p, a)
    if a.iterations < 1:
        p.error(f"--iterations {a.iterations}: expected at least 1")
    if a.random_search < 0:
        p.error(f"--random-search {a.random_search}: expected 0 (none) or a number of random designs")
    from jaxsled.design import DESIGN_FIELDS, split_name

    for name in a.params:
        try:
            field, _ = split_name(name)
        except ValueError as err:
            p.error(f"--params {name}: {err}")
        if field not in DESIGN_FIELDS:
            p.error(f"--params {name}: unknown design variable; expected some of {', '.join(DESIGN_FIELDS)} "
                    "(or field[slipper index], e.g. gap_m[0])")
    if a.chunk_tracks < 1:
        p.error(f"--chunk-tracks {a.chunk_tracks}: expected at least 1 track seed per chunk")
    from jaxsled import executor

    if a.cluster is not None:
        try:
            executor.check_address(a.cluster, "--cluster")
        except ValueError as err:
            p.error(str(err))
    if a.tracks < 4 or a.gaps < 3:
        p.error(f"--tracks {a.tracks}, --gaps {a.gaps}: expected at least 4 tracks and 3 gaps")
    if not 1.0 <= a.start_mm <= 3.0:
        p.error(f"--start-mm {a.start_mm}: expected a gap inside the design bounds 1.0-3.0 mm")
    _cli.start()

    import equinox as eqx
    import numpy as np

    import jaxsled
    from jaxsled import design, montecarlo, plots, records, stats, store

    log = _cli.log_fn(a)
    wall0 = time.perf_counter()
    for name in OUTPUTS:  # an earlier run's outputs would look current until this run rewrites them
        (a.out / name).unlink(missing_ok=True)
    chunk_store = store.ResultStore(a.out / "chunks")
    if not a.resume:
        chunk_store.clear()
    case = jaxsled.load_case(a.case_folder)
    worn_at = None
    window = montecarlo.Window(duration_s=0.03, settle_s=0.01) if a.quick else montecarlo.Window()
    if a.after_wear:
        from jaxsled import wear, workflow

        log("[optimise_gap] design after wear: pass 1 and the wear surrogate")
        sur = wear.load_case_surrogate(a.case_folder)
        profile, s_w, wr = workflow.wear_for_windows(case, sur, window.vx_m_s)  # h at the window's start
        case = eqx.tree_at(lambda c: c.wear, case, profile)
        worn_at = dict(window_position_m=s_w, wear_height_mm=float(np.interp(s_w, wr.s_grid_m, wr.height_m) * 1e3))
        log(f"[optimise_gap]   window at s = {s_w:.0f} m, wear height there {worn_at['wear_height_mm']:.3f} mm")
    n_gaps, n_tracks = a.gaps, a.tracks
    seeds = np.arange(a.seed, a.seed + n_tracks)
    space = design.Space.build(a.params, case=case)
    gaps_mm = np.linspace(1.0, 3.0, n_gaps)

    # 1. sweep: every gap on the same tracks, in stored chunks of seeds
    t = time.perf_counter()
    with executor.open_executor(a.cluster) as ex:
        scheme = montecarlo.default_scheme(case)  # a gap changes no time scale: one step for every design
        chunks = executor.make_chunks(case, {"gap_m": gaps_mm * 1e-3}, seeds, window, scheme, a.chunk_tracks,
                                      ex.platform())
        log(f"[optimise_gap] sweep: {n_gaps} gaps x {n_tracks} tracks, window {window.duration_s} s at "
            f"{window.vx_m_s} m/s, {len(chunks)} chunks on {ex!r}"
            + (f" ({len(chunk_store)} stored chunks in {chunk_store.folder})" if a.resume else ""))
        values = store.run_chunks(ex, chunk_store, chunks, progress=not a.quiet, label="sweep")
    sweep = montecarlo.MCResult.of(values, seeds)
    sweep_wall = time.perf_counter() - t
    for g, m, s in zip(gaps_mm, sweep.mean_g, sweep.se_g):
        log(f"[optimise_gap]   gap {g:.2f} mm: {m:.2f} +- {s:.2f} g")
    sweep_min, _, sweep_ci = stats.curve_minimum(gaps_mm, sweep.values_g)
    sweep_windows = int(sweep.values_g.size)

    # 2. the estimator against the sweep's central finite-difference slopes (per unit of u = (gap - 1 mm) / 2 mm)
    _, fd_slope, fd_se = design.sweep_slopes(gaps_mm, sweep.values_g)
    log(f"[optimise_gap] validating the {a.estimator} estimator at {n_gaps - 2} interior gaps")

    def validate(val_seeds, val_tracks, note):
        v = design.validate_estimator(a.estimator, case, gaps_mm[1:-1], fd_slope, fd_se, val_seeds, val_tracks,
                                      window, note)
        z = np.array(v["difference_in_combined_se"])
        log(f"[optimise_gap]   {note}: within 1 (2) combined SE at {np.sum(z <= 1)} ({np.sum(z <= 2)})/{z.size} gaps, "
            f"within the sum of the SEs at {round(v['agree_sum_se_fraction'] * z.size)}/{z.size}; largest "
            f"{z.max():.2f} SE; {sum(v['fd_significant'])} significant FD slopes, signs "
            f"{'agree' if v['sign_agrees_where_significant'] else 'DISAGREE'}")
        return v

    val_seeds = seeds + n_tracks  # independent tracks, then the sweep's own
    tracks = montecarlo.window_tracks(case, window, seeds)
    validation = validate(val_seeds, montecarlo.window_tracks(case, window, val_seeds), "independent tracks")
    validation_common = validate(seeds, tracks, "the sweep's tracks")
    eg, ese = np.array(validation["estimator_g_per_u"]), np.array(validation["estimator_se"])

    # 3. optimiser: at most half the sweep's windows (a quarter of the random search's, with --random-search)
    rs_tracks = 8
    budget = (a.random_search * rs_tracks) // 4 if a.random_search else sweep_windows // 2
    directions = 2 if a.estimator == "smoothed" else 1
    per_sample = 2 * directions if a.estimator == "smoothed" else 2 * len(space.names)
    opt_tracks = max(2, budget // (a.iterations * per_sample))
    if a.random_search:
        opt_tracks = rs_tracks
        directions = max(1, budget // (a.iterations * 2 * opt_tracks)) if a.estimator == "smoothed" else 1
    if a.random_search:  # one set of tracks, shared with the random designs it is compared with
        opt_seeds = seeds[:opt_tracks] if opt_tracks <= n_tracks else np.arange(a.seed, a.seed + opt_tracks)
    else:  # fresh tracks at every iteration
        opt_seeds = np.arange(a.seed + 2 * n_tracks, a.seed + 2 * n_tracks + a.iterations * opt_tracks
                              ).reshape(a.iterations, opt_tracks)
    u0 = space.start(case, gap_m=a.start_mm * 1e-3)
    log(f"[optimise_gap] optimiser: {a.estimator}, {a.iterations} iterations x {opt_tracks} tracks"
        + (" (the same at every iteration)" if a.random_search else " (fresh at every iteration)")
        + (f" x {directions} directions" if a.estimator == "smoothed" else "")
        + f" (budget {budget} windows), start " + ", ".join(f"{n} = {v:.4g}" for n, v in
                                                             zip(space.names, np.asarray(space.to_si(u0)))))
    t = time.perf_counter()
    estimator = design.Smoothed(sigma=0.2, directions=directions) if a.estimator == "smoothed" else a.estimator
    history = design.optimise(case, space, u0, opt_seeds, estimator=estimator, iterations=a.iterations,
                              window=window, log=log)
    opt_wall = time.perf_counter() - t
    opt_windows = int(sum(h.get("windows", 0) for h in history))
    if opt_windows > budget:
        log(f"[optimise_gap] note: {opt_windows} windows exceed the budget of {budget} (at least 2 tracks and one "
            "estimate per iteration); raise --tracks or --random-search, or lower --iterations")
    gap_names = [n for n in space.names if design.split_name(n)[0] == "gap_m"]
    gaps_path = (np.array([np.mean([h["design"][n] for n in gap_names]) * 1e3 for h in history])
                 if gap_names else None)  # the common gap, or the mean of per-slipper gaps
    tail = gaps_path[len(gaps_path) // 2:] if gaps_path is not None else None
    optimum = float(tail.mean()) if tail is not None else None
    optimum_ci = (float(np.percentile(tail, 5)), float(np.percentile(tail, 95))) if tail is not None else None

    final_u = np.array(history[-1]["u"])
    comparison = None
    if a.random_search:
        log(f"[optimise_gap] random search: {a.random_search} designs x {len(opt_seeds)} tracks (the optimiser's)")
        rs_u = np.random.default_rng(a.seed).uniform(size=(a.random_search, len(space.names)))
        rs = montecarlo.evaluate(case, space.designs(np.vstack([rs_u, final_u])), opt_seeds, window)
        best = int(np.argmin(rs.mean_g[:-1]))
        final_j = float(rs.mean_g[-1])
        comparison = dict(random_designs=a.random_search, tracks=len(opt_seeds),
                          random_best_g=float(rs.mean_g[best]),
                          random_best_design={k: np.asarray(v)[0].tolist()
                                              for k, v in space.designs(rs_u[best:best + 1]).items()},
                          optimiser_final_g=final_j, optimiser_final_se_g=float(rs.se_g[-1]),
                          relative_to_random_best=(final_j - float(rs.mean_g[best])) / float(rs.mean_g[best]),
                          random_windows=int(a.random_search * len(opt_seeds)), optimiser_windows=opt_windows,
                          cost_ratio=opt_windows / (a.random_search * len(opt_seeds)))
        log(f"[optimise_gap]   random best {rs.mean_g[best]:.2f} g, optimiser {final_j:.2f} g "
            f"({comparison['relative_to_random_best']:+.1%}) at {comparison['cost_ratio']:.2f} of the cost")
        # the best of N noisy estimates is biased low (winner's curse): re-score both on fresh tracks,
        # enough of them that the paired difference resolves the 1 % target (its SE about 0.7 %)
        n_fresh = 16 * n_tracks
        fresh_seeds = np.arange(a.seed + 10_000, a.seed + 10_000 + n_fresh)
        fresh = montecarlo.evaluate(case, space.designs(np.vstack([rs_u[best], final_u])), fresh_seeds, window)
        diff = fresh.values_g[1] - fresh.values_g[0]
        comparison.update(fresh_tracks=int(n_fresh), fresh_random_best_g=float(fresh.mean_g[0]),
                          fresh_random_best_se_g=float(fresh.se_g[0]), fresh_optimiser_g=float(fresh.mean_g[1]),
                          fresh_optimiser_se_g=float(fresh.se_g[1]), fresh_difference_g=float(diff.mean()),
                          fresh_difference_se_g=float(diff.std(ddof=1) / np.sqrt(diff.size)),
                          fresh_relative=float(diff.mean() / fresh.mean_g[0]))
        log(f"[optimise_gap]   on {n_fresh} fresh tracks: random best {fresh.mean_g[0]:.2f} +- {fresh.se_g[0]:.2f} g, "
            f"optimiser {fresh.mean_g[1]:.2f} +- {fresh.se_g[1]:.2f} g ({comparison['fresh_relative']:+.1%} +- "
            f"{comparison['fresh_difference_se_g'] / fresh.mean_g[0]:.1%}, paired)")

    result = dict(
        random_search=comparison, after_wear=worn_at,
        optimum_gap_mm=optimum, optimum_gap_ci_mm=optimum_ci,
        optimum_note="mean of the second half of the iterates (of the slippers' mean gap with per-slipper "
                     "gaps); interval: their 5-95 % range",
        sweep_min_gap_mm=sweep_min, sweep_min_gap_ci_mm=sweep_ci,
        optimum_inside_sweep_ci=bool(optimum is not None and sweep_ci[0] <= optimum <= sweep_ci[1]),
        paper_optimum_gap_mm=PAPER_OPTIMUM_MM,
        iterations=a.iterations, estimator=a.estimator, params=list(space.names),
        optimiser_windows=opt_windows, sweep_windows=sweep_windows,
        optimiser_cost_over_sweep=opt_windows / sweep_windows,
        wall_s=None, sweep_wall_s=sweep_wall, optimiser_wall_s=opt_wall,
        sweep_chunks=dict(chunk_tracks=a.chunk_tracks, chunks=len(chunks), executor=repr(ex), resumed=a.resume),
        sweep=dict(gaps_mm=gaps_mm.tolist(), mean_g=sweep.mean_g.tolist(), se_g=sweep.se_g.tolist(),
                   seeds=seeds.tolist(), values_g=sweep.values_g.tolist()),
        validation=validation, validation_common_tracks=validation_common, history=history,
        window=dict(t_s=window.t_s, vx_m_s=window.vx_m_s, duration_s=window.duration_s, settle_s=window.settle_s),
        quick=a.quick,
    )
    log("[optimise_gap] writing figures")
    figs = {
        "sweep.png": plots.gap_sweep(gaps_mm, sweep.mean_g, sweep.se_g, sweep_min, sweep_ci, path_mm=gaps_path,
                                     path_g=[h.get("objective_g") for h in history], paper_mm=PAPER_OPTIMUM_MM),
        "iterations.png": plots.optimiser_history(history, space.names),
        "estimator_validation.png": plots.estimator_validation(gaps_mm[1:-1], fd_slope, fd_se, eg, ese, a.estimator),
    }
    for name, fig in figs.items():
        fig.savefig(a.out / name, dpi=110)
    result["wall_s"] = time.perf_counter() - wall0
    records.write_json(a.out / "optimise.json", result, records.provenance(
        a.case_folder, case.name, scheme=scheme, seeds=seeds, validation_seeds=val_seeds,
        optimiser_seeds=opt_seeds))
    log(f"[optimise_gap] sweep minimum {sweep_min:.2f} mm (90 % CI {sweep_ci[0]:.2f}-{sweep_ci[1]:.2f}); "
        + (f"optimiser {optimum:.2f} mm ({'inside' if result['optimum_inside_sweep_ci'] else 'outside'} the CI) "
           if optimum is not None else "")
        + f"with {opt_windows} windows against the sweep's {sweep_windows}; paper 1.9 mm; "
        f"wrote {a.out}/ in {result['wall_s']:.1f} s")
    return result


cli = _cli.command_line(main)  # the command line: XLA host devices, one per allowed core


if __name__ == "__main__":
    cli()
