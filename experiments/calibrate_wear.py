"""Calibrate the wear surrogate's one free scale, spacing_m, to the paper's wear height.

Runs pass 1 of the two-pass workflow (mu = 0.2, no wear, track seed of case.json), computes h(s)
with the current wear.json, and rescales spacing_m (the wear rate is exactly proportional to
1 / spacing_m) so that h at the run's max displacement is 0.9875 mm (Dang et al. 2022, Sec. V.A).
Writes the value back to jaxsled/data/dang2022/wear.json.

    python -m experiments.calibrate_wear [--dry-run]
"""

from __future__ import annotations

import argparse
import json

from experiments import _cli

TARGET_M = 0.9875e-3  # paper, Sec. V.A: wear height at the max sliding displacement (6916 m)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dry-run", action="store_true", help="print the calibrated value without writing it")
    a = p.parse_args(argv)
    _cli.start()
    import jaxsled
    from jaxsled import wear, workflow
    from jaxsled.case import DATA_DIR

    path = DATA_DIR / "dang2022" / "wear.json"
    sur = wear.load_surrogate(path)
    _, sol, inputs = workflow.pass_one(jaxsled.load_case("dang2022"), progress=True)
    wr = workflow.wear_from_pass_one(sol, inputs, sur)
    h_end = float(wr.height_m[-1])
    spacing = sur.spacing_m * h_end / TARGET_M
    print(f"[calibrate_wear] h({wr.s_grid_m[-1]:.0f} m) = {h_end * 1e3:.4f} mm with spacing {sur.spacing_m:.6g} m; "
          f"calibrated spacing_m = {spacing:.6g} m")
    print(f"[calibrate_wear] wear rates [um/m] at Mach 0.5..5: {[round(r * 1e6 * sur.spacing_m / spacing, 4) for r in wr.rates_m_per_m]}")
    if not a.dry_run:
        spec = json.loads(path.read_text())
        spec["surrogate"]["spacing_m"] = float(f"{spacing:.6g}")
        path.write_text(json.dumps(spec, indent=2) + "\n")
        print(f"[calibrate_wear] wrote {path.name}")


if __name__ == "__main__":
    main()
