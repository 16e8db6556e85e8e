"""Calibrate the release case's (dang2022_release) thrust levels so the full model (mu = 0.2, no wear) reaches the paper's
max displacement 6916 m and max velocity 1760 m/s at t_total = 9.475 s (Table 2).

Knobs: alpha scales the two equivalent-thrust levels before t2 (first and second stage pushing),
beta the third-stage level. Newton iteration on (alpha, beta) with finite-difference Jacobians,
each evaluation one full run with the package's default scheme on track seed 0. Writes the levels into
case.json and regenerates thrust.csv (experiments.build_paper_case).

    python -m experiments.calibrate_paper_case [--iterations 3]
"""

from __future__ import annotations

import argparse
import json

from experiments import _cli

TARGET_S_M, TARGET_V_M_S = 6916.0, 1760.0


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--iterations", type=int, default=3)
    a = p.parse_args(argv)
    _cli.start()
    import numpy as np

    import jaxsled
    from experiments import build_paper_case as bpc

    spec_path = bpc.OUT / "case.json"
    base = json.loads(spec_path.read_text())["thrust_levels_N"]
    case0 = jaxsled.load_case(bpc.OUT)

    def run(levels):
        bpc.write(levels)
        case = jaxsled.load_case(bpc.OUT, track=case0.track)
        sol = jaxsled.simulate(case)
        ys = np.asarray(sol.ys)
        return np.array([ys[:, 0].max(), ys[:, 1].max()])

    def levels_of(p):
        return [base[0] * p[0], base[1] * p[0], base[2] * p[1]]

    pv = np.array([1.0, 1.0])
    target = np.array([TARGET_S_M, TARGET_V_M_S])
    for it in range(a.iterations):
        f0 = run(levels_of(pv))
        print(f"iteration {it}: alpha, beta = {pv}, s_max = {f0[0]:.1f} m, v_max = {f0[1]:.2f} m/s", flush=True)
        if np.all(np.abs(f0 / target - 1) < 2e-3):
            break
        jac = np.zeros((2, 2))
        for k in range(2):
            dp = np.zeros(2)
            dp[k] = 0.01
            jac[:, k] = (run(levels_of(pv + dp)) - f0) / 0.01
        pv = pv + np.linalg.solve(jac, target - f0)
    final = levels_of(pv)
    bpc.write(final)
    f = run(final)
    print(f"final levels {[round(x, 1) for x in final]} N: s_max = {f[0]:.1f} m, v_max = {f[1]:.2f} m/s")


if __name__ == "__main__":
    main()
