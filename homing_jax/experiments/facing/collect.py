"""The recording policies of the facing study's fixed sample sets (the static key ``collect``).

The paper records its 2,000 samples once on the robot and does not say how the robot chose its
moves meanwhile; ``experiments/facing/data.py`` records a set with any :class:`~homing_jax.tasks.
facing_data.Collector`, and this module builds the named ones (``COLLECT_POLICIES``):
``"uniform"`` (a uniformly random action), ``"rule"`` (the paper's eps-greedy ``eps_pi`` = 0.25
around the best hand-made 5-action rule) and ``"learner"`` (DSOM-Q at the paper's parameters,
acting eps-greedy 0.25 and learning online while it records). :func:`sample_set` is
``cached_samples`` with the policy attached; :func:`record_sets` writes sets into a folder.
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from homing_jax.experiments.facing import data as D
from homing_jax.experiments.facing.cache import CACHE_DIR, cached_table
from homing_jax.experiments.facing.data import COLLECT_POLICIES, Collector
from homing_jax.experiments.facing.protocol import rule_policy
from homing_jax.learners.dsom_q import DSOMQHyper, build_dsom_q
from homing_jax.tasks.facing import RETINA5, calibration, make_facing, task_hyper
from homing_jax.types import ObsSpec, Transition

COLLECT_EPS = 0.25  # the paper's epsilon-greedy exploration, eps_pi
RULE_SLOW_BELOW = 0.65  # the best rule5 under paper_rule (0.383 +- 0.004; docs/facing.md)


def collector(policy: str, threshold: float, num_actions: int = 5, eps: float = COLLECT_EPS):
    """The recording policy ``policy`` (:data:`COLLECT_POLICIES`) as a :class:`Collector`.

    Every policy reads the retina's dims 0-2 only, so a 5-stripe set makes the same moves as
    the 3-stripe set of its seed.

    Args:
        policy: ``"uniform"``, ``"rule"`` or ``"learner"`` (see the module docstring).
        threshold: the reward threshold the hand-made rule's stop test uses.
        num_actions: the task's actions (5).
        eps: exploration of ``"rule"`` and ``"learner"`` (the paper's eps_pi, 0.25).

    Raises:
        ValueError: an unknown policy.
    """
    if policy not in COLLECT_POLICIES:
        raise ValueError(f"collect must be one of {COLLECT_POLICIES}, got {policy!r}")

    def stateless(key):
        del key
        return ()

    def keep(key, state, transition):
        del key, transition
        return state

    if policy == "uniform":
        return Collector(
            stateless, lambda k, s, obs: jax.random.randint(k, (), 0, num_actions), keep
        )
    if policy == "rule":
        rule = rule_policy(5, RULE_SLOW_BELOW, threshold)

        def act_rule(key, state, obs):
            del state
            k_coin, k_a = jax.random.split(key)
            explore = jax.random.uniform(k_coin) < eps
            a = jax.random.randint(k_a, (), 0, num_actions)
            return jnp.where(explore, a, rule(obs[:3])).astype(jnp.int32)

        return Collector(stateless, act_rule, keep)

    learner = build_dsom_q(ObsSpec(shape=(3,), dtype=jnp.float32), num_actions)
    hyper = DSOMQHyper(eps_l=0.1, eps_l_after=0.1, n_b=0.0, eps_pi=eps)  # 5 actions, paper

    def observe(key, state, t):
        three = t.replace(obs=t.obs[:3], next_obs=t.next_obs[:3])
        return learner.update(key, state, three, hyper)[0]

    return Collector(
        lambda k: learner.init(k, hyper),
        lambda k, s, obs: learner.act_one(k, s, obs[:3], hyper, hyper.eps_pi),
        observe,
    )


def record_sets(
    source: str,
    seeds,
    calibration_name: str,
    collect: str,
    out_dir: Path,
    n: int = 2000,
) -> dict[int, int]:
    """Record the 3- and 5-stripe sets of ``seeds`` into ``out_dir`` (files named as
    ``experiments/facing/data.py::cached_samples`` reads them; existing files are kept) -> seed:
    rewarded transitions.

    The 5-stripe set is recorded and its dims 0-2 are the 3-stripe set (the moves read dims
    0-2 only), on the table as in MJX (where one compiled call records every missing seed).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cal = calibration(calibration_name)
    hyper = task_hyper(calibration_name)
    pol = None if collect == "uniform" else collector(collect, cal.threshold)
    names = {
        s: [D._sample_file(source, n, s, k, calibration_name, collect) for k in (5, 3)]
        for s in seeds
    }
    todo = [s for s in seeds if not all((out_dir / f).is_file() for f in names[s])]
    if source == "mjx" and todo:
        keys = jnp.stack([jax.random.PRNGKey(s) for s in todo])
        task = make_facing(cal.scene, retina=RETINA5)
        sets = D.collect_samples_mjx(keys, task, hyper, n, collector=pol)
        made = dict(zip(todo, sets, strict=True))
    else:
        table = cached_table(stripes=5, scene=cal.scene)
        made = {
            s: jax.tree.map(
                np.asarray,
                D.collect_samples_table(jax.random.PRNGKey(s), table, hyper, n, collector=pol),
            )
            for s in todo
        }
    for s, out in made.items():
        three = out.replace(obs=out.obs[:, :3], next_obs=out.next_obs[:, :3])
        D._save(out_dir / names[s][0], out)
        D._save(out_dir / names[s][1], three)
    counts = {}
    for s in seeds:
        with np.load(out_dir / names[s][1]) as z:
            counts[s] = D.rewarded_count(Transition(**{k: z[k] for k in z.files}), cal.threshold)
    return counts


def sample_set(
    source: str = "table",
    n: int = 2000,
    seed: int = 0,
    stripes: int = 3,
    calibration_name: str | None = None,
    collect: str = "uniform",
    cache_dir: Path = CACHE_DIR,
) -> Transition:
    """The fixed sample set recorded by ``collect`` (cached; recorded on first use): as
    ``experiments/facing/data.py::cached_samples``, with the named policy built here.

    Raises:
        ValueError: an unknown policy, or a policy other than uniform for the earlier
            calibrations (their sets were recorded uniformly).
    """
    pol = None
    if collect != "uniform":
        thr = calibration(calibration_name).threshold if calibration_name else 1.4
        pol = collector(collect, thr)
    return D.cached_samples(source, n, seed, cache_dir, stripes, calibration_name, collect, pol)
