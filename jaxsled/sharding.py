"""Split a batch over the local JAX devices (CPU host devices or accelerators) with jax.sharding.

`split(tree)` pads every leaf's leading (batch) axis to a multiple of the device count, by
repeating its last entry, and places the tree with a NamedSharding along that axis, so one jit of
a vmapped function runs each device's share. Callers slice the results back to the batch size.
With one device the tree is returned as it is.

Known: on CPU host devices the split program agrees with the one-device program to 1 ulp, not
bit for bit (tests/test_montecarlo.py records both); the batch size alone does not change bits.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def split(tree, devices=None):
    """(tree padded and sharded along its leading axis, batch size before padding)."""
    devices = jax.devices() if devices is None else list(devices)
    sizes = {np.shape(a)[0] for a in jax.tree.leaves(tree)}
    if len(sizes) != 1:
        raise ValueError(f"sharding.split: leaves with different leading sizes {sorted(sizes)}; expected one batch axis")
    n = sizes.pop()
    if len(devices) == 1:
        return tree, n
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    pad = (-n) % len(devices)
    if pad:
        tree = jax.tree.map(lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)]), tree)
    sharding = NamedSharding(Mesh(np.array(devices), ("batch",)), PartitionSpec("batch"))
    return jax.device_put(tree, sharding), n
