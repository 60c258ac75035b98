"""Every traced key of every built-in preset acts, or the preset declares it inert.

For each preset (built small: vector observations, two robots, one short chunk) and each traced
key it lists, the key alone is perturbed (zeroed, and doubled plus a bit) and the first chunk is run
from the same seed: the key *acts* when some perturbation changes the chunk's metrics or the
learner state. The test is two-sided: a key that does not act must be declared inert by the
trainer (``trainer.inert_hyper(hyper)``, ``engine/inert.py``), and a key declared inert must
indeed not act (a declaration that refused a working key would be a bug too).

All perturbations of a preset (and of presets with the same static program, such as the
paper's facing settings) run as one vmapped batch: one compile per distinct program. Presets of
one program that declare the same inert keys are run once, from the first one's values.

The small builds change settings that no inert declaration depends on (observation, sizes,
counts). Two hyper values make effects observable within one short chunk: the homing target
radius is widened so that robots reach it (else ``task.reward.found`` could not be seen to act),
the facing zone is widened (threshold 1.2) so that draws are rewarded, growth steps due within
a run are moved into the chunk, and ``eval.*`` keys, which act only in the test protocol, are
checked there with the paper's turning rule in place of the untrained learner. Note that
``obs="state"`` has no lidar: ``task.reward.free_ahead`` is declared inert there (under the
presets' own camera-lidar it acts).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from homing_jax.engine.loop import as_arrays, hyper_leaves
from homing_jax.launch import overrides, presets
from homing_jax.sim.carry import batched_like

# the DQN homing presets differ in settings no declaration depends on (scene, double DQN,
# clipping, the budget stop, updates per move, the random warm-up, the weight init): made
# equal, they share one program
DQN_SMALL = dict(obs="state", network="mlp", stack=1, n_envs=2, steps_per_chunk=32, n_chunks=1,
                 max_steps=6, learning_starts=4, batch_size=4, replay_size=64, n_episodes=3,
                 count_only_successes=False, scene="room8", double_dqn=False, max_grad_norm=None,
                 stop_at_budget=False, updates_per_step=1, random_warmup=False,
                 network_kwargs={"weight_init": "uniform"},
                 # fresh starts after a crash: the report's restart at the same start shows a
                 # 32-move chunk too few states (dqn_fast's in-sight weights then never acted)
                 collision_reset="new")  # fmt: skip
FACING_SMALL = dict(n_iterations=200, eval_every=200)
DQN_FACING_SMALL = dict(n_iterations=64, eval_every=64, n_envs=2, batch_size=4, learning_starts=4,
                        replay_size=128, n_episodes=3)  # fmt: skip
# hyper values that make an effect visible within one short chunk (see the module docstring):
# a wider homing target (two operating points: mostly collisions, mostly successes) and facing
# zone, so that rewards happen; growth steps due within a run are moved into the chunk
OBSERVABLE = ({"task.target_radius_m": 2.0, "task.threshold": 1.2},
              {"task.target_radius_m": 3.5, "task.threshold": 1.2})  # fmt: skip
GROWTH_KEYS = ("learner.n_b", "learner.n_p")


def _observable(trainer, base) -> list:
    leaves = hyper_leaves(base)
    points = []
    for point in OBSERVABLE:
        out = {k: v for k, v in point.items() if k in leaves}
        for key in GROWTH_KEYS:  # a growth due within the run happens within the first chunk
            if key in leaves and 0 < float(leaves[key]) < 1e29:
                out[key] = trainer.iterations_per_chunk // 2
        if out not in [p for p, _ in points]:
            points.append((out, overrides.apply_hyper(base, out)))
    return [b for _, b in points]


def _evaluation_acts(trainer, base, key: str) -> bool:
    # an eval.* key acts in the test protocol only: an untrained learner's greedy policy
    # (the facing one stops at once, where turn noise cannot act) is replaced by the paper's
    # turning rule (experiments/facing/protocol.py::rule_policy)
    from homing_jax.experiments.facing.protocol import rule_policy
    from homing_jax.types import EvalPolicy

    rule = jax.vmap(rule_policy(trainer.task.num_actions))
    policy = EvalPolicy(init=lambda obs: obs, act=lambda p, obs, first: (rule(obs), p))
    runs = []
    value = hyper_leaves(base)[key]
    for h in [base] + [overrides.apply_hyper(base, {key: v}) for v in
                       (*_perturbed(value)[:1], 0.5 * float(value))]:  # fmt: skip
        h = as_arrays(h)
        out = trainer.evaluator.evaluate(jax.random.PRNGKey(1), policy, h.task, None, h.eval)
        runs.append(jax.device_get(out))
    return any(any(not np.array_equal(r[m], runs[0][m]) for m in r) for r in runs[1:])


# the generic preset with the DQN homing presets' settings: the same program, one compile
# (its own default, no exploration schedule, differs from them only by the learner's epsilon
# acting, which the inert declarations cover: tests/test_contract.py)
GENERIC_SMALL = dict(
    task={"obs": "state", "max_steps": 6, "scene": "room8", "collision_reset": "new"},
    learner={"network": "mlp", "double_dqn": False, "max_grad_norm": None,
             "network_kwargs": {"weight_init": "uniform"}},
    train=dict(n_envs=2, steps_per_chunk=32, n_chunks=1, learning_starts=4, batch_size=4,
               replay_size=64, adaptive_lr=True, stack=1, random_warmup=False,
               exploration={"strategy": "episodic_action", "n_episodes": 3,
                            "count_only_successes": False}),
)  # fmt: skip


def _small(preset: presets.Preset) -> dict:
    trainer, _ = preset.build()
    keys, _ = overrides.static_keys(preset, trainer)
    if "train" in keys:
        return GENERIC_SMALL
    if "obs" in keys:
        return DQN_SMALL
    return DQN_FACING_SMALL if preset.name == "dqn_facing" else FACING_SMALL


def _perturbed(value) -> list:
    # zero (one where the value is zero), and doubled plus a bit: one of them moves any
    # threshold, rate or weight within the chunk's range
    x = np.asarray(value)
    if x.dtype.kind in "iu":
        return [1 if x == 0 else 0, 2 * int(x) + 1]
    return [1.0 if x == 0 else 0.0, 2.0 * float(x) + 0.1]


def _program_key(trainer) -> str:
    # presets whose small builds are the same program share one compile
    static = dataclasses.replace(trainer.static, name="")  # the run name compiles nothing
    parts = (
        static,
        getattr(trainer.task, "static", None),
        type(trainer.task),
        type(trainer.learner),
        getattr(trainer.learner, "static", None),
        trainer.n_datasets,
    )
    return repr(parts)


def _cases():
    # presets of one program are run as one batch; of those, presets whose declarations are
    # the same are run from the first one's hyper (their values decide nothing declared)
    groups: dict[str, list] = {}
    for name in sorted(presets.BUILTIN_PRESETS):
        preset = presets.get_preset(name)
        trainer, preset_hyper = preset.build(**_small(preset))
        base = overrides.apply_hyper(trainer.default_hyper(), preset_hyper)
        group = groups.setdefault(_program_key(trainer), [])
        if all(trainer.inert_hyper(base) != t.inert_hyper(b) for _, t, b in group):
            group.append((name, trainer, base))
    return list(groups.values())


CASES = _cases()


def group_bases(group):
    return [(name, base) for name, _, base in group]


@pytest.mark.parametrize("group", CASES, ids=lambda g: "+".join(n for n, _, _ in g))
def test_every_traced_key_acts_or_is_declared_inert(group):
    trainer = group[0][1]
    hypers, owners = [], []  # owners[i] = (preset, point, key) perturbed in hypers[i]
    for name, _, preset_base in group:
        for point, base in enumerate(_observable(trainer, preset_base)):
            hypers.append(base)
            owners.append((name, point, None))
            for key, value in hyper_leaves(base).items():
                for v in _perturbed(value):
                    try:  # a value out of the key's range (a discount of 2) falls back to half,
                        h = overrides.apply_hyper(base, {key: v})  # a refused integer 0 to 1
                    except ValueError:
                        low = 1 if np.asarray(value).dtype.kind in "iu" and v == 0 else None
                        h = overrides.apply_hyper(base, {key: low or 0.5 * float(value)})
                    hypers.append(h)
                    owners.append((name, point, key))
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *[as_arrays(h, on_host=True) for h in hypers])

    def first_chunk(h):
        # every carry leaf batched from the start (sim/carry.py): one batching pass of the
        # chunk's loop body under this vmap (the run time of this test does not matter)
        carry = batched_like(trainer.init(jax.random.PRNGKey(0), h), jax.tree.leaves(h)[0])
        carry, metrics = trainer.run_chunk(carry, h)
        return metrics, trainer.learner_state(carry)

    out = jax.tree.leaves(jax.device_get(jax.jit(jax.vmap(first_chunk))(stacked)))
    acts: dict[tuple[str, str], bool] = {}
    for i, (name, point, key) in enumerate(owners):
        if key is not None:
            b = owners.index((name, point, None))
            changed = any(not np.array_equal(x[i], x[b], equal_nan=True) for x in out)
            acts[(name, key)] = acts.get((name, key), False) or changed
    for (name, key), acted in list(acts.items()):
        if not acted and key.startswith("eval."):
            base = _observable(trainer, dict(group_bases(group))[name])[0]
            acts[(name, key)] = _evaluation_acts(trainer, base, key)
    problems = []
    for name, _, base in group:
        inert = trainer.inert_hyper(base)
        for key in hyper_leaves(base):
            if not acts[(name, key)] and key not in inert:
                problems.append(f"{name}: {key} does not act in the first chunk and is not "
                                "declared inert")  # fmt: skip
            if acts[(name, key)] and key in inert:
                problems.append(f"{name}: {key} acts but is declared inert ({inert[key]})")
    assert not problems, "\n".join(problems)
