"""Compare gradient estimators of the expected Mach-5 RMS with respect to the gap: bias and variance per cost.

At each of --gaps-mm, the reference is the central finite difference of the ensemble mean on
--ref-tracks tracks (common tracks, step --h in u = (gap - 1 mm) / 2 mm). Each estimator runs on
its own number of tracks (a disjoint seed range from the reference's); the table gives its mean and
standard error, its bias against the reference (with the combined standard error), its wall time
(second call, after compile) and its variance per unit cost, SE^2 x wall seconds (the variance an
estimate costing one second would have). Writes estimators.json and estimators.md to --out.

    python -m experiments.compare_estimators [--out DIR] [--quick]
"""

from __future__ import annotations

import time

from experiments import _cli


def main(argv=None):
    p = _cli.parser(__doc__, "out/compare_estimators", quick=False, quiet=False)
    p.add_argument("--gaps-mm", type=float, nargs="+", default=[1.5, 1.9, 2.5])
    p.add_argument("--ref-tracks", type=int, default=None, help="tracks of the reference slopes (default 128)")
    p.add_argument("--tracks", type=int, default=None, help="tracks per estimate (pathwise: a quarter; default 32)")
    p.sized_defaults = {"ref_tracks": 128, "tracks": 32}
    p.add_argument("--h", type=float, default=0.2, help="finite-difference step in u (default %(default)s = 0.4 mm; the tables in docs/results.md were measured with 0.1)")
    p.add_argument("--quick", action="store_true", help="short windows and few tracks (a smoke test)")
    a = p.parse_args(argv)
    a.ref_tracks, a.tracks = _cli.sized(p, a, "ref_tracks", 8), _cli.sized(p, a, "tracks", 4)
    _cli.check(p, a)
    for g in a.gaps_mm:
        if not 1.0 <= g <= 3.0:
            p.error(f"--gaps-mm {g}: expected gaps inside the design bounds 1.0-3.0 mm")
    _cli.start()
    import numpy as np

    import jaxsled
    from jaxsled import design, montecarlo, records

    case = jaxsled.load_case(a.case_folder)
    window = montecarlo.Window(duration_s=0.02, settle_s=0.005) if a.quick else montecarlo.Window()
    n_ref, n = a.ref_tracks, a.tracks
    space = design.Space.build(("gap_m",))
    ref_seeds = np.arange(5000, 5000 + n_ref)
    seeds = np.arange(1000, 1000 + n)
    estimators = {  # name: (estimator, tracks)
        "pathwise (whole window)": (design.Pathwise(), max(2, n // 4)),
        "truncated (2 ms)": (design.Pathwise(horizon_s=0.002), n),
        "truncated (10 ms)": (design.Pathwise(horizon_s=0.010), n),
        "smoothed (sigma 0.2, 4 directions)": (design.Smoothed(sigma=0.2, directions=4, key=0), n),
        f"finite difference (h {a.h})": (design.FiniteDifference(h=a.h), n),
    }
    rows = []
    for g in a.gaps_mm:
        u = space.to_unit([g * 1e-3])
        ref = design.fd_gradient(case, space, u, ref_seeds, h=a.h, window=window)
        print(f"[compare_estimators] gap {g} mm: reference {ref.grad[0]:.2f} +- {ref.se[0]:.2f} g/u "
              f"({ref.windows} windows)", flush=True)
        for name, (estimator, k) in estimators.items():
            estimator(case, space, u, seeds[:k], window=window)  # compile
            t = time.perf_counter()
            est = estimator(case, space, u, seeds[:k], window=window)
            wall = time.perf_counter() - t
            bias = float(est.grad[0] - ref.grad[0])
            comb = float(np.hypot(est.se[0], ref.se[0]))
            rows.append(dict(gap_mm=g, estimator=name, tracks=int(k), grad_g_per_u=float(est.grad[0]),
                             se=float(est.se[0]), reference=float(ref.grad[0]), reference_se=float(ref.se[0]),
                             bias=bias, bias_in_combined_se=bias / comb if comb > 0 else float("inf"),
                             wall_s=wall, windows=int(est.windows),
                             variance_per_cost=float(est.se[0] ** 2 * wall)))
            print(f"[compare_estimators]   {name}: {est.grad[0]:.4g} +- {est.se[0]:.3g} (bias {bias:+.3g}, "
                  f"{bias / comb if comb > 0 else float('inf'):+.1f} SE) in {wall:.2f} s", flush=True)
    records.write_json(a.out / "estimators.json", dict(rows=rows, window=dict(
        duration_s=window.duration_s, settle_s=window.settle_s, vx_m_s=window.vx_m_s),
        unit="g per unit u, u = (gap - 1 mm) / 2 mm", quick=a.quick), records.provenance(a.case_folder, a.case, seeds=seeds, reference_seeds=ref_seeds))
    lines = ["| gap [mm] | estimator | tracks | dJ/du [g] | SE | reference | bias [SE] | wall [s] | SE^2 x wall |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['gap_mm']} | {r['estimator']} | {r['tracks']} | {r['grad_g_per_u']:.4g} | {r['se']:.3g} | "
                     f"{r['reference']:.3g} +- {r['reference_se']:.2g} | {r['bias_in_combined_se']:+.1f} | "
                     f"{r['wall_s']:.2f} | {r['variance_per_cost']:.3g} |")
    records.atomic_write_text(a.out / "estimators.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return rows


cli = _cli.command_line(main)  # the command line: XLA host devices, one per allowed core


if __name__ == "__main__":
    cli()
