"""A resumable result store of finished chunks in an output folder, and `run_chunks` on top of it.

`ResultStore(folder)` keeps one NumPy .npz file per finished chunk, named by its key
(`executor.chunk_key`: a hash of the case's content, designs, seeds, window, scheme, device
platform and package version), and index.json listing them. Every file is written atomically
(records.atomic_write_bytes: a temporary file in the same folder, then a rename), so after an
interrupt (Ctrl-C or a kill) the folder holds complete chunks only. `run_chunks` evaluates what
the store lacks through an executor, stores each chunk as it finishes, shows a tqdm bar on stderr
(windows done/total, windows/s, remaining time, the stage's name) and returns the values in seed
order: the same bits whether the run was interrupted and resumed or not.
"""

from __future__ import annotations

import io
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from . import records
from .executor import chunk_key

INDEX = "index.json"


class ResultStore:
    """Finished chunks in `folder`: <key>.npz (values [g], key, seeds) and index.json."""

    def __init__(self, folder):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        index = self.folder / INDEX
        self.index = records.read_json(index, "result-store index")["chunks"] if index.exists() else {}

    def path(self, key):
        return self.folder / f"{key}.npz"

    def get(self, key, shape):
        """The stored values of chunk `key` (an array of `shape`), or None when it is not stored."""
        path = self.path(key)
        if not path.exists():
            return None
        with np.load(path) as f:
            stored_key, values = str(f["key"]), f["values"]
        if stored_key != key or values.shape != tuple(shape):
            raise ValueError(f"{path}: holds chunk {stored_key} of shape {values.shape}; expected chunk {key} of "
                             f"shape {tuple(shape)} (run without --resume to clear the store)")
        return values

    def put(self, key, values, meta):
        """Store a finished chunk's values (atomically) and list it in the index with `meta`."""
        buf = io.BytesIO()
        np.savez(buf, values=np.asarray(values), key=np.array(key), seeds=np.asarray(meta["seeds"]))
        records.atomic_write_bytes(self.path(key), buf.getvalue())
        self.note(key, meta)

    def note(self, key, meta):
        """List a stored chunk in the index (rewritten atomically)."""
        self.index[key] = records.jsonable(meta)
        records.write_json(self.folder / INDEX, dict(chunks=self.index))

    def clear(self):
        """Remove every chunk file, the index and temporary files left by an interrupted write."""
        for pattern in ("*.npz", INDEX, ".*.tmp"):
            for p in self.folder.glob(pattern):
                p.unlink()
        self.index = {}

    def __len__(self):
        return len(list(self.folder.glob("*.npz")))


def chunk_meta(chunk, label):
    """The index entry of a chunk: the stage's label, its seeds, design count and platform."""
    return dict(label=label, seeds=chunk.seeds, designs=_n_designs(chunk), platform=chunk.platform)


def _n_designs(chunk):
    return next(iter(chunk.designs.values())).shape[0] if chunk.designs else 1


def run_chunks(executor, store, chunks, progress, label):
    """Values (D, S) [g] of all chunks, concatenated in chunk (seed) order: those in `store` reused, the
    rest evaluated by `executor` and stored as each finishes. progress: a tqdm bar on stderr named `label`."""
    keys = [chunk_key(c) for c in chunks]
    shapes = [(_n_designs(c), c.seeds.size) for c in chunks]
    values = [store.get(k, s) for k, s in zip(keys, shapes)]
    for c, k, v in zip(chunks, keys, values):
        if v is not None and k not in store.index:  # written, then interrupted before the index was
            store.note(k, chunk_meta(c, label))
    todo = [i for i, v in enumerate(values) if v is None]
    windows = [d * s for d, s in shapes]
    bar = tqdm(total=sum(windows), initial=sum(windows) - sum(windows[i] for i in todo), desc=label, unit="windows",
               file=sys.stderr, disable=not progress)
    try:
        for j, vals in executor.map_unordered([chunks[i] for i in todo]):
            i = todo[j]
            store.put(keys[i], vals, chunk_meta(chunks[i], label))
            values[i] = vals
            bar.update(windows[i])
    except KeyboardInterrupt:
        done = sum(v is not None for v in values)
        print(f"\n[{label}] interrupted: {done} of {len(chunks)} chunks are stored in {store.folder}; "
              "rerun with --resume to finish", file=sys.stderr, flush=True)
        raise
    finally:
        bar.close()
    return np.concatenate(values, axis=1)
