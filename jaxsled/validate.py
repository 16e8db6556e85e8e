"""Input checks that run in NumPy before anything is traced or compiled.

Each raises ValueError naming the field, the offending value and what was expected.
"""

from __future__ import annotations

import difflib
from pathlib import Path

import numpy as np


def finite_array(name, values, ndim=1, min_size=1):
    """Float64 NumPy copy of `values`, checked finite, of rank ndim and at least min_size entries."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim != ndim:
        raise ValueError(f"{name}: expected a {ndim}-D array; got shape {arr.shape}")
    if arr.size < min_size:
        raise ValueError(f"{name}: expected at least {min_size} values; got {arr.size}")
    bad = np.flatnonzero(~np.isfinite(arr.ravel()))
    if bad.size:
        raise ValueError(f"{name}: value {arr.ravel()[bad[0]]} at index {bad[0]} is not finite; expected finite numbers")
    return arr


def increasing(name, values):
    """Finite, strictly increasing 1-D float64 array (a table's abscissa)."""
    arr = finite_array(name, values, min_size=2)
    steps = np.diff(arr)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0])
        raise ValueError(f"{name}: expected strictly increasing values; got {arr[i + 1]} after {arr[i]} (index {i + 1})")
    return arr


def positive(name, values, allow_zero=False):
    """Finite array whose entries are > 0 (or >= 0 with allow_zero)."""
    arr = np.asarray(values, dtype=np.float64)
    flat = arr.ravel()
    bad_finite = np.flatnonzero(~np.isfinite(flat))
    if bad_finite.size:
        raise ValueError(f"{name}: value {flat[bad_finite[0]]} is not finite; expected a finite number")
    bad = np.flatnonzero(flat < 0) if allow_zero else np.flatnonzero(flat <= 0)
    if bad.size:
        rel = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name}: value {flat[bad[0]]} at index {bad[0]}; expected {rel}")
    return arr


def check_keys(where, spec, allowed, required=()):
    """Strict keys: an unknown key is an error with a did-you-mean; so is a missing required one."""
    if not isinstance(spec, dict):
        raise ValueError(f"{where}: {type(spec).__name__} {spec!r}; expected a JSON object")
    for k in spec:
        if k not in allowed:
            near = difflib.get_close_matches(k, allowed, n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise ValueError(f"{where}: unknown key {k!r}{hint} (expected some of {sorted(allowed)})")
    missing = [k for k in required if k not in spec]
    if missing:
        raise ValueError(f"{where}: missing {missing}")


def concrete_fields(obj, positive=(), nonnegative=(), finite=()):
    """__check_init__ helper: the named fields of an equinox Module, where concrete (not traced), are
    finite and > 0 / >= 0 / finite; the error names the class, the field and the value."""
    import jax

    cls = type(obj).__name__
    for names, ok, want in ((positive, lambda v: v > 0, "> 0"), (nonnegative, lambda v: v >= 0, ">= 0"),
                            (finite, lambda v: True, "")):
        for name in names:
            v = getattr(obj, name)
            if isinstance(v, jax.core.Tracer):
                continue
            arr = np.asarray(v, dtype=np.float64)
            if not np.all(np.isfinite(arr)) or not np.all(ok(arr)):
                raise ValueError(f"{cls}.{name} = {v}; expected a finite value" + (f" {want}" if want else ""))


GAP_PLAUSIBLE_M = (5e-5, 0.02)  # a slipper-rail gap outside 0.05-20 mm is a unit mistake, not a design


def gap_m(name, values):
    """Finite gaps [m] in 0.05-20 mm: a larger one is likely millimetres given as metres, a smaller one
    (below the static sag of a few um the slippers would rest on both faces) likely a gap divided twice."""
    arr = positive(name, values)
    if arr.size and arr.max() > GAP_PLAUSIBLE_M[1]:
        raise ValueError(f"{name}: {arr.max()} m; a slipper-rail gap above 20 mm is implausible: this looks like "
                         "millimetres (gaps are in metres, e.g. 1.9e-3)")
    if arr.size and arr.min() < GAP_PLAUSIBLE_M[0]:
        raise ValueError(f"{name}: {arr.min()} m; a slipper-rail gap below 0.05 mm is implausible (the slippers' "
                         "static sag is a few um): gaps are in metres, e.g. 1.9e-3")
    return arr


def read_csv_columns(path, columns):
    """{column: 1-D float array} from a CSV file with a header row; a missing column is an error."""
    path = Path(path)
    with path.open() as f:
        header = [c.strip() for c in f.readline().strip().split(",")]
    missing = [c for c in columns if c not in header]
    if missing:
        raise ValueError(f"{path.name}: missing column(s) {missing}; found {header}, expected {list(columns)}")
    data = np.genfromtxt(path, delimiter=",", names=True, comments="#")
    return {c: np.atleast_1d(data[c]) for c in columns}
