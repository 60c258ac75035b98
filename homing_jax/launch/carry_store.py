"""A batch's training carry to and from its checkpoint unit (``homing_jax.io.run_store``):
the replay as bulk, the learner in its own file, the rest in the batch record."""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

from homing_jax.launch.distributed import _get


def split_carry(carry: Any) -> tuple[Any, Any]:
    """``(core, bulk)`` of a training carry: ``bulk`` is its replay buffer (None if it has
    none), ``core`` the rest (learner, robots, schedule), which every checkpoint keeps."""
    bulk = getattr(carry, "replay", None)
    if bulk is None or not hasattr(carry, "replace"):
        return carry, None
    return carry.replace(replay=None), bulk


def _without_learner(core: Any) -> Any | None:
    # The learner is saved in its own file (what `eval` and `init_from` read): the batch
    # checkpoint leaves it out rather than writing it twice. Carries without a `learner`
    # field are saved whole.
    if getattr(core, "learner", None) is None or not hasattr(core, "replace"):
        return None
    return core.replace(learner=None)


def save_unit(store, g: Any, b: int, chunk: int, carry, metrics, runs, with_bulk: bool):
    """Write one chunk's files as a unit: bulk (if due), learner, then the batch checkpoint,
    which records their names, sizes and checksums and so commits them (a kill before it
    leaves the previous unit in force); then drop the files neither this unit nor the
    previous one needs, so disk use stays bounded (see :mod:`homing_jax.io.run_store`)."""
    core, bulk = split_carry(carry)
    files = []
    if bulk is not None and with_bulk:
        files.append(store.save_bulk(g.index, b, _get(bulk), chunk))
    host = _get(core)
    files.append(store.save_learner(g.index, b, chunk, g.trainer.learner_state(host), runs))
    rest = _without_learner(host)
    store.save_batch(g.index, b, host if rest is None else rest, metrics, chunk, runs, files)
    store.prune(g.index, b)


def restore_unit(store, g: Any, b: int, template: Any, quiet: bool) -> tuple[Any, dict]:
    """Carry and metrics of batch ``b``'s newest whole checkpoint unit (the store verified it
    and fell back to the previous unit where the newest is damaged). A replay saved at the
    same chunk is restored (then the resume is bit-identical); otherwise the replay restarts
    empty (zeros are an empty ring) and is refilled by the next ``learning_starts``
    transitions."""
    core_t, bulk_t = split_carry(template)
    rest_t = _without_learner(core_t)
    chunk = store.chunks_done(g.index, b)
    if rest_t is None:
        core, metrics = store.load_batch(g.index, b, core_t)
    else:
        rest, metrics = store.load_batch(g.index, b, rest_t)
        core = rest.replace(learner=store.load_learner(g.index, b, chunk, core_t.learner))
    if bulk_t is None:
        return core, metrics
    bulk = store.load_bulk(g.index, b, bulk_t, chunk)
    if bulk is None:
        bulk = jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), bulk_t)
        if not quiet:
            print(
                f"group {g.index} batch {b}: no replay saved at chunk {chunk}; "
                "it restarts empty and refills before learning resumes"
            )
    return core.replace(replay=bulk), metrics
