"""Measured run data in: a test's time series, the paper's run statistics computed from them, and an
error table against a simulation.

A test-data file is a CSV with a header row (lines starting with '#' are comments: say there where
the data come from). Columns, SI units in the names:

- ``t_s``: time since ignition [s], strictly increasing (required);
- ``x_m``: displacement along the track [m] and/or ``vx_m_s``: velocity [m/s] (radar; at least
  one; the other is derived: velocity by central differences, displacement by the trapezoid rule);
- ``ay_front_g`` or ``ay_front_m_s2``: vertical acceleration of the front slipper (accelerometer;
  optional, in g or m/s^2 as the name says).

Every value must be finite (a gap in the record is a separate file, not a NaN); unknown columns are
errors with a did-you-mean, and values that look like the wrong unit (times in ms, speeds in km/h,
displacements in km) are errors naming the likely mistake.

The statistics are those of `analysis.summarise` for a simulation, under the same names: time of
the maximum velocity, maximum displacement and velocity (Table 2), RMS a_y in +-25 m/s speed
windows (Fig. 24) at 1700 m/s and from the line through the 800-1700 m/s windows, max |a_y|.
Samples of a_y (not averages) give the RMS at any sampling rate for a signal not locked to the
rate (a broadband vibration); the spectrogram needs a rate of at least twice the highest
frequency of interest.
"""

from __future__ import annotations

import difflib
from pathlib import Path

import equinox as eqx
import numpy as np

from . import analysis, solve
from .dynamics import VX, X
from .loads import G_M_S2

COLUMNS = ("t_s", "x_m", "vx_m_s", "ay_front_g", "ay_front_m_s2")
SPEED_CENTRES_M_S = np.arange(100.0, 1800.0, 100.0)  # the windows of Fig. 24 (as reproduce_paper)
FIT_SPEEDS_M_S = np.arange(800.0, 1701.0, 100.0)  # the line through them gives the RMS at 1700 m/s
STATISTICS = ("total_time_s", "max_displacement_m", "max_velocity_m_s", "rms_ay_front_g_at_1700",
              "rms_ay_front_g_at_1700_linear_fit", "max_abs_ay_front_g")


class TestSeries(eqx.Module):
    """A measured run: times [s], displacement [m], velocity [m/s], front a_y [m/s^2] (or None), as
    NumPy arrays; `source` names the file, `derived` says which columns were derived from others."""

    __test__ = False  # not a pytest class

    t_s: np.ndarray
    x_m: np.ndarray
    vx_m_s: np.ndarray
    ay_front_m_s2: np.ndarray | None
    source: str = eqx.field(static=True)
    derived: str = eqx.field(static=True)

    def __repr__(self):
        return (f"TestSeries({self.source}: {self.t_s.size} samples over {self.t_s[0]:g}-{self.t_s[-1]:g} s"
                f"{'' if self.ay_front_m_s2 is None else ', with a_y'}; derived {self.derived or 'nothing'})")


def from_arrays(t_s, x_m=None, vx_m_s=None, ay_front_m_s2=None, source="arrays"):
    """A checked TestSeries from arrays (SI); see the module docstring for the checks."""
    t = _finite(source, "t_s", t_s)
    if t.size < 3:
        raise ValueError(f"{source}: t_s has {t.size} samples; expected at least 3")
    step = np.diff(t)
    if np.any(step <= 0):
        i = int(np.flatnonzero(step <= 0)[0]) + 1
        raise ValueError(f"{source}: t_s is not strictly increasing at row {i} ({t[i - 1]:g} then {t[i]:g} s); "
                         "expected times sorted, without repeats")
    if t[-1] > 1000.0:
        raise ValueError(f"{source}: t_s reaches {t[-1]:g} s; a powered sled run lasts seconds: this looks like "
                         "milliseconds (t_s is in seconds)")
    if x_m is None and vx_m_s is None:
        raise ValueError(f"{source}: neither x_m nor vx_m_s; expected at least one radar column")
    x = None if x_m is None else _finite(source, "x_m", x_m, t.size)
    v = None if vx_m_s is None else _finite(source, "vx_m_s", vx_m_s, t.size)
    if v is not None and np.max(np.abs(v)) > 4000.0:
        raise ValueError(f"{source}: vx_m_s reaches {np.max(np.abs(v)):g}; above 4000 m/s is implausible for a "
                         "rocket sled: this looks like km/h (vx_m_s is in m/s)")
    derived = []
    if v is None:
        v = np.gradient(x, t)
        derived.append("vx_m_s from x_m")
    if x is None:
        x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * step)])
        derived.append("x_m from vx_m_s (x = 0 at the first sample)")
    elif vx_m_s is not None:  # both given: they must agree
        run = float(np.sum(0.5 * (v[1:] + v[:-1]) * step))
        dx = float(x[-1] - x[0])
        if abs(run) > 10.0 and not 0.8 <= dx / run <= 1.25:
            raise ValueError(f"{source}: x_m moves {dx:g} while vx_m_s integrates to {run:g} m; expected the two "
                             "to agree within 20 %" + (": x_m looks like km" if 5e-4 < dx / run < 2e-3 else ""))
    a = None if ay_front_m_s2 is None else _finite(source, "ay_front", ay_front_m_s2, t.size)
    return TestSeries(t, x, v, a, source, "; ".join(derived))


def load_test_data(path):
    """A TestSeries from a CSV file (module docstring); every error names the file and the column."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except OSError as err:
        raise ValueError(f"{path}: cannot read the test-data file ({err.strerror})") from err
    rows = [ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    if not rows:
        raise ValueError(f"{path}: no header row; expected a CSV with columns among {list(COLUMNS)}")
    header = [c.strip() for c in rows[0].split(",")]
    for c in header:
        if c not in COLUMNS:
            near = difflib.get_close_matches(c, COLUMNS, n=1)
            raise ValueError(f"{path}: unknown column {c!r}" + (f"; did you mean {near[0]!r}?" if near else "")
                             + f" (expected t_s and some of {list(COLUMNS[1:])}, SI units in the names)")
    if len(set(header)) != len(header):
        raise ValueError(f"{path}: repeated columns in {header}")
    if "t_s" not in header:
        raise ValueError(f"{path}: no t_s column; expected time since ignition [s]")
    if "ay_front_g" in header and "ay_front_m_s2" in header:
        raise ValueError(f"{path}: both ay_front_g and ay_front_m_s2; expected one accelerometer column")
    data = np.empty((len(rows) - 1, len(header)))
    for i, ln in enumerate(rows[1:]):
        cells = ln.split(",")
        if len(cells) != len(header):
            raise ValueError(f"{path}: data row {i + 1} has {len(cells)} values for {len(header)} columns")
        for j, cell in enumerate(cells):
            try:
                data[i, j] = float(cell)
            except ValueError:
                raise ValueError(f"{path}: data row {i + 1}, column {header[j]}: {cell.strip()!r} is not a number") \
                    from None
    col = {c: data[:, j] for j, c in enumerate(header)}
    ay = col.get("ay_front_m_s2", None if "ay_front_g" not in col else col["ay_front_g"] * G_M_S2)
    return from_arrays(col["t_s"], col.get("x_m"), col.get("vx_m_s"), ay, source=str(path))


def _finite(source, name, values, n=None):
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != 1 or (n is not None and arr.size != n):
        raise ValueError(f"{source}: {name} has shape {arr.shape}; expected one value per time ({n or 'N'},)")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise ValueError(f"{source}: {name} is {arr[bad[0]]} at row {bad[0] + 1}; expected finite values (split the "
                         "record at a gap rather than marking it with NaN)")
    return arr


def rms_by_speed_g(series, v_centres=SPEED_CENTRES_M_S, half_width_m_s=25.0):
    """RMS front a_y [g] of the samples with |v - v_c| <= half_width (time-weighted); NaN where no a_y or no samples."""
    out = np.full(np.size(v_centres), np.nan)
    if series.ay_front_m_s2 is None:
        return out
    w = analysis.step_weights(series.t_s)
    for i, vc in enumerate(np.atleast_1d(v_centres)):
        out[i] = analysis.rms_nonzero(series.ay_front_m_s2, w, np.abs(series.vx_m_s - vc) <= half_width_m_s) / G_M_S2
    return out


def statistics(series, half_width_m_s=25.0):
    """The run statistics of a TestSeries (STATISTICS), and its RMS by speed [g] over SPEED_CENTRES_M_S."""
    i = int(np.argmax(series.vx_m_s))
    by_speed = rms_by_speed_g(series, SPEED_CENTRES_M_S, half_width_m_s)
    fit = rms_by_speed_g(series, FIT_SPEEDS_M_S, half_width_m_s)
    a = series.ay_front_m_s2
    return dict(total_time_s=float(series.t_s[i]), max_displacement_m=float(np.max(series.x_m)),
                max_velocity_m_s=float(series.vx_m_s[i]),
                rms_ay_front_g_at_1700=float(rms_by_speed_g(series, [1700.0], half_width_m_s)[0]),
                rms_ay_front_g_at_1700_linear_fit=analysis.line_at(FIT_SPEEDS_M_S, fit, 1700.0),
                max_abs_ay_front_g=float("nan") if a is None else float(np.max(np.abs(a)) / G_M_S2)), by_speed


def simulation_statistics(summary, solution, half_width_m_s=25.0):
    """The same statistics of a simulated run: from `analysis.summarise`'s summary and the Solution."""
    by_speed = analysis.rms_by_speed(solution.ts, solution.ys, SPEED_CENTRES_M_S, half_width_m_s)
    return {k: float(summary[k]) for k in STATISTICS}, by_speed


def error_table(measured, simulated):
    """Rows {statistic, measured, simulated, difference, relative} (simulated - measured; NaN where either is)."""
    rows = []
    for k in STATISTICS:
        m, s = measured[k], simulated[k]
        d = s - m
        rows.append(dict(statistic=k, measured=m, simulated=s, difference=d,
                         relative=d / m if np.isfinite(d) and m != 0 else float("nan")))
    return rows


def error_markdown(rows, by_speed_measured, by_speed_simulated, source):
    """The error table and the RMS by speed side by side, as markdown."""
    fmt = lambda v: "n/a" if not np.isfinite(v) else f"{v:.4g}"  # noqa: E731
    out = [f"# Simulation against test data ({source})", "", "| statistic | test | simulation | difference | relative |",
           "|---|---|---|---|---|"]
    for r in rows:
        rel = "n/a" if not np.isfinite(r["relative"]) else f"{r['relative']:+.1%}"
        out.append(f"| {r['statistic']} | {fmt(r['measured'])} | {fmt(r['simulated'])} | {fmt(r['difference'])} | {rel} |")
    out += ["", "RMS front a_y [g] by speed window (+-25 m/s):", "", "| speed [m/s] | test | simulation |", "|---|---|---|"]
    for v, m, s in zip(SPEED_CENTRES_M_S, by_speed_measured, by_speed_simulated):
        out.append(f"| {v:.0f} | {fmt(m)} | {fmt(s)} |")
    return "\n".join(out) + "\n"


def synthetic_record(solution, case, rate_hz=1000.0, noise_m=0.5, noise_m_s=0.5, noise_g=2.0, seed=0):
    """(t_s, x_m, vx_m_s, ay_front_m_s2) of a simulated run sampled at rate_hz [Hz] (the nearest saved
    steps) with white measurement noise of RMS noise_m [m] on displacement, noise_m_s [m/s] on
    velocity and noise_g [g] on a_y, drawn with `seed`. For examples and tests, not data."""
    ts = np.asarray(solution.ts)
    idx = np.unique(np.searchsorted(ts, np.arange(ts[0], ts[-1], 1.0 / rate_hz)))
    sub = solve.Solution(solution.ts[idx], solution.ys[idx], solution.num_steps, solution.scheme)
    ys = np.asarray(sub.ys)
    ay = analysis.step_outputs(sub, case)["ay_front_m_s2"]
    rng = np.random.default_rng(seed)
    n = idx.size
    return (ts[idx], ys[:, X] + rng.normal(0, noise_m, n), ys[:, VX] + rng.normal(0, noise_m_s, n),
            ay + rng.normal(0, noise_g * G_M_S2, n))
