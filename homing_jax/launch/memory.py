"""A plan's memory, estimated from shapes before anything compiles, and checked.

Per static group and per device, from the shapes of the group's training carry
(``jax.eval_shape`` of its vmapped ``init`` at the batch's size: nothing is allocated):

* ``replay`` -- the replay ring (frames x capacity x robots x runs for a camera spec);
* ``params`` and ``optimiser`` -- the learner's state (online and target networks; the
  optimiser's moments and counters: fields named ``opt*``);
* ``robots`` -- the rest of the carry (simulator states, observation stacks, counters);
* ``rendering`` -- a camera observation's per-move buffers, ``n_envs x image_px^2 x`` 4
  channels of float32, 4 copies (colour, depth, the ray hits and their reduction), for the
  runs a device computes side by side (``vmap_width``, else all of its runs).

The total is a lower bound of what XLA allocates (its temporaries are known only after the
compile). :func:`check` refuses a plan whose total exceeds the device's memory (``jax``
``memory_stats()['bytes_limit']``, else the host's available RAM) before the compile, naming
the largest part and the key that lowers it.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import jax

from homing_jax.engine.trainer_types import program_parts
from homing_jax.errors import UserError

PARTS = ("replay", "params", "optimiser", "robots", "rendering")
_RENDER_COPIES = 4


def _bytes(tree: Any) -> int:
    return sum(int(x.size) * x.dtype.itemsize for x in jax.tree.leaves(tree) if hasattr(x, "dtype"))


def human(n: float) -> str:
    """``n`` bytes as text (``1.5 GiB``)."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(n) < 1024 or unit == "TiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"


@dataclasses.dataclass
class GroupMemory:
    """The estimate of one static group, per device.

    Attributes:
        group: the group's index.
        runs: runs per device in one batch.
        parts: bytes per device of each of :data:`PARTS`.
        keys: the key (and its value) that lowers each part.
    """

    group: int
    runs: int
    parts: dict[str, int]
    keys: dict[str, str]

    @property
    def total(self) -> int:
        """Bytes per device of all parts."""
        return sum(self.parts.values())

    def line(self) -> str:
        """One line: the total and its non-zero parts."""
        parts = ", ".join(f"{k} {human(v)}" for k, v in self.parts.items() if v)
        runs = f"{self.runs} run{'s' if self.runs != 1 else ''}"
        return f"group {self.group}: about {human(self.total)} per device ({runs}: {parts})"

    def largest(self) -> str:
        """The part that weighs most."""
        return max(self.parts, key=lambda k: self.parts[k])


def _statics(trainer: Any) -> list[Any]:
    parts = program_parts(trainer)
    both = (parts.static, getattr(parts.task, "static", None))
    return [s for s in both if s is not None]


def _static(trainer: Any, *names: str) -> tuple[str, Any] | None:
    for st in _statics(trainer):
        for n in names:
            if hasattr(st, n):
                return n, getattr(st, n)
    return None


def _split_learner(state: Any) -> tuple[int, int]:
    # (params, optimiser) bytes of a learner state: fields named opt* are the optimiser's
    fields = getattr(state, "__dataclass_fields__", None)
    items = (
        {f: getattr(state, f) for f in fields}
        if fields
        else dict(state)
        if isinstance(state, dict)
        else {"params": state}
    )
    opt = sum(_bytes(v) for k, v in items.items() if str(k).startswith("opt"))
    return _bytes(state) - opt, opt


def estimate_group(
    g: Any, carry: Any, size: int, n_dev: int, width: int | None = None
) -> GroupMemory:
    """The estimate of group ``g`` from ``carry``, the shapes of one batch's carry
    (``size`` runs over ``n_dev`` devices; ``width`` runs side by side, else all)."""
    tr = g.trainer
    bulk = getattr(carry, "replay", None)
    core = carry.replace(replay=None) if bulk is not None and hasattr(carry, "replace") else carry
    learner = jax.eval_shape(tr.learner_state, core) if hasattr(tr, "learner_state") else None
    params, opt = _split_learner(learner) if learner is not None else (0, 0)
    runs = max(1, size // max(n_dev, 1))
    per = lambda n: -(-n // max(n_dev, 1))  # noqa: E731  (a batch's share of one device)
    robots = max(0, _bytes(core) - _bytes(learner)) if learner is not None else _bytes(core)
    render = 0
    obs = _static(tr, "obs")
    px = _static(tr, "image_px")
    envs = _static(tr, "n_envs")
    if obs and px and "camera" in str(obs[1]):
        side = min(width or runs, runs)
        render = side * (envs[1] if envs else 1) * px[1] ** 2 * 4 * 4 * _RENDER_COPIES
    replay_key = _static(tr, "replay_size", "buffer_size")
    keys = {
        "replay": (f"{replay_key[0]} (now {replay_key[1]})" if replay_key else "the replay size"),
        "params": "the network's size (network, hidden_sizes)",
        "optimiser": "the network's size (network, hidden_sizes)",
        "robots": (f"n_envs (now {envs[1]})" if envs else "the robots per run"),
        "rendering": (f"image_px (now {px[1]}) or vmap_width" if px else "vmap_width"),
    }
    parts = {
        "replay": per(_bytes(bulk)),
        "params": per(params),
        "optimiser": per(opt),
        "robots": per(robots),
        "rendering": render,
    }
    if runs > 1:
        for k in ("replay", "robots"):
            keys[k] += f" or max_batch (now {runs * n_dev} runs per call)"
    return GroupMemory(g.index, runs, parts, keys)


def device_limit(device: Any = None) -> tuple[int | None, str]:
    """``(bytes, what)``: the device's memory limit (``memory_stats()['bytes_limit']``), else
    the host's available RAM (None where neither is known)."""
    device = device or jax.local_devices()[0]
    try:
        stats = device.memory_stats() or {}
    except Exception:  # some backends do not implement it
        stats = {}
    if stats.get("bytes_limit"):
        return int(stats["bytes_limit"]), f"{device.device_kind} memory"
    try:
        with open("/proc/meminfo") as f:
            info = {ln.split(":")[0]: ln.split()[1] for ln in f if ":" in ln}
        return int(info["MemAvailable"]) * 1024, "the host's available RAM"
    except (OSError, KeyError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"), "the host's free RAM"
    except (ValueError, OSError, AttributeError):
        return None, "unknown"


def check(estimates: list[GroupMemory], yes: bool, limit: tuple[int | None, str]) -> None:
    """Refuse a plan whose largest group does not fit ``limit`` (:func:`device_limit`)
    unless ``yes``.

    Raises:
        UserError: naming the group, its estimate, the limit and the key to lower.
    """
    size, what = limit
    if yes or size is None or not estimates:
        return
    worst = max(estimates, key=lambda e: e.total)
    if worst.total <= size:
        return
    part = worst.largest()
    raise UserError(
        f"the plan does not fit: {worst.line()}, more than the {human(size)} of {what}; "
        f"lower {worst.keys[part]} (its {part} is the largest part), or pass --yes to try anyway"
    )


def preset_estimate(preset: str, runs: int = 1) -> GroupMemory:
    """The estimate of ``runs`` runs of preset ``preset`` at its defaults on one device (what
    ``homing-jax show`` prints)."""
    from homing_jax.engine.batching import stack_inputs
    from homing_jax.launch.sweep_plan import plan
    from homing_jax.launch.sweep_spec import parse_spec

    spec = parse_spec({"preset": preset, "seeds": runs})
    g = plan(spec)[0][0]
    keys, hyper = stack_inputs(g, [(g.config_ids[0], s) for s in range(runs)], spec.seed)
    carry = jax.eval_shape(jax.vmap(g.trainer.init), keys, hyper)
    return estimate_group(g, carry, runs, 1)


def check_plan(groups, layouts, vmap_width, sharding, devices, yes: bool, quiet: bool) -> None:
    """The plan's memory per group from the carry's shapes (traced, not compiled: the sweep's
    metric check reuses the trace), printed, and refused before any compile when it cannot
    fit the device (:func:`check`)."""
    from homing_jax.launch.programs import _programs

    estimates = []
    for g, (_, size) in zip(groups, layouts, strict=True):
        init, _ = _programs(g.trainer, sharding, vmap_width)
        carry = init.eval_shape(*abstract_inputs(g, size, sharding))
        estimates.append(estimate_group(g, carry, size, len(devices), vmap_width))
    limit = device_limit(devices[0])
    if not quiet:
        of = f" of {human(limit[0])} ({limit[1]})" if limit[0] else ""
        for e in estimates[:4]:
            print(f"memory: {e.line()}{of}")
        if len(estimates) > 4:
            print(f"memory: ... {len(estimates) - 4} more groups")
    check(estimates, yes, limit)


def abstract_inputs(g: Any, size: int, sharding: Any):
    """``(keys, hyper)`` of a batch of group ``g`` as sharded shapes: the sweep's batch inputs
    without the data."""
    from homing_jax.engine.batching import stack_inputs

    def sds(x):
        return jax.ShapeDtypeStruct((size, *x.shape[1:]), x.dtype, sharding=sharding)

    keys, hyper = stack_inputs(g, [(g.config_ids[0], 0)], 0)
    return jax.tree.map(sds, keys), jax.tree.map(sds, hyper)
