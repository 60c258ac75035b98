"""The task/learner contract and the inert-key refusal (no compile: everything here plans).

* a task or learner missing a required member, or a member of a capability it declares, is
  refused when built, naming the member;
* ``train``, ``sweep`` and the Python API refuse an override that another setting makes inert,
  before anything compiles, naming both keys; the shipped ``dqn_lr_gamma`` spec plans 9
  distinct configs (its learning rate acts);
* a learner with no learning rate reports none.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import pytest

import homing_jax as hj
from homing_jax import contract
from homing_jax.cli import main
from homing_jax.errors import UserError
from homing_jax.launch import overrides
from homing_jax.launch.sweep_plan import plan
from homing_jax.launch.sweep_spec import parse_spec
from homing_jax.learners.dqn import build_dqn
from homing_jax.types import ObsSpec

LR_MESSAGE = ("override 'learner.lr' does not act: learner.lr is set every move by "
              "adaptive_lr=true; set adaptive_lr=false to sweep it")  # fmt: skip


class _Task:
    num_actions = 2
    obs_spec = ObsSpec(shape=(3,), dtype=jnp.float32)
    static = dataclasses.make_dataclass("S", [("max_steps", int, 5), ("autoreset", str, "x")])()
    success_metric = "success"
    capabilities = frozenset()

    def default_hyper(self):
        return None

    def reset(self, key, hyper, model):
        raise NotImplementedError

    def step(self, key, state, action, hyper, model):
        raise NotImplementedError


def test_a_missing_member_is_named():
    assert contract.check_task(_Task()).capabilities == frozenset()
    no_metric = type("NoMetric", (_Task,), {"success_metric": property(lambda s: _missing())})
    with pytest.raises(contract.ContractError, match="has no 'success_metric'"):
        contract.check_task(no_metric())
    relabels = type("Relabels", (_Task,), {"capabilities": frozenset({"relabel"}),
                                          "relabel": lambda s, t, h: t})  # fmt: skip
    with pytest.raises(contract.ContractError, match="'relabel' but has no 'relabel_reads'"):
        contract.check_task(relabels())
    undeclared = type("Undeclared", (_Task,), {"evaluate": lambda s, *a: {}})
    with pytest.raises(contract.ContractError, match="defines 'evaluate' but does not declare"):
        contract.check_task(undeclared())
    with pytest.raises(contract.ContractError, match="unknown capabilities"):
        contract.check_task(type("Odd", (_Task,), {"capabilities": frozenset({"fly"})})())


def _missing():
    raise AttributeError("success_metric")


def test_a_learner_without_hyper_names_is_refused_when_registered_and_built():
    dqn = build_dqn(ObsSpec((3,), jnp.float32), 2, network="mlp")
    assert contract.check_learner(dqn).names == contract.HyperNames("lr", "gamma", "epsilon")

    class Bare:  # a learner of the old protocol: no hyper_names, no capabilities
        num_actions, update_mode = 2, "replay"
        init = default_hyper = act = update = staticmethod(lambda *a: None)

    hj.register_learner("test_bare_learner", lambda spec, n: Bare(), replace=True)
    with pytest.raises(contract.ContractError, match="has no 'hyper_names'"):
        hj.make_learner("test_bare_learner", ObsSpec((3,), jnp.float32), 2)


def test_the_shipped_lr_gamma_spec_sweeps_nine_distinct_configs():
    groups, records = plan(parse_spec("train/sweeps/dqn_lr_gamma.toml"))
    assert len(groups) == 1
    pairs = {(r["hyper"]["learner.lr"], r["hyper"]["learner.gamma"]) for r in records}
    assert len(records) == 9 and len(pairs) == 9
    assert not groups[0].trainer.static.adaptive_lr


def test_its_old_form_refuses_before_compile():
    spec = parse_spec("train/sweeps/dqn_lr_gamma.toml")
    spec.overrides.pop("adaptive_lr")  # the preset's default: the report's adaptive rate
    with pytest.raises(UserError, match=LR_MESSAGE):
        plan(spec)


def test_train_sweep_and_the_api_refuse_an_inert_key(tmp_path, capsys):
    assert main(["train", "dqn_homing", "learner.lr=1e-3", "--out", str(tmp_path / "a")]) == 2
    assert LR_MESSAGE in capsys.readouterr().err
    assert not (tmp_path / "a").exists()  # nothing written
    with pytest.raises(UserError, match=LR_MESSAGE):
        hj.train("dqn_homing", out=tmp_path / "b", quiet=True, **{"learner.lr": 1e-3})
    with pytest.raises(UserError, match="learner.tau is read only by Polyak"):
        overrides.resolve("dqn_homing", {"learner.tau": 0.01})
    with pytest.raises(UserError, match="exploration.decay_lo is the per-action decay"):
        overrides.resolve("dqn_homing", {"strategy": "episodic", "exploration.decay_lo": 0.9})
    with pytest.raises(UserError, match="task.reward.step is not read by reward 'dynamic'"):
        overrides.resolve("dqn_homing", {"reward": "dynamic", "task.reward.step": -2.0})
    with pytest.raises(UserError, match="learner.epsilon is replaced every move"):
        overrides.resolve("dqn_homing", {"learner.epsilon": 0.2})
    # with the adaptive rate off, the same key acts and is accepted
    _, hyper, _, _ = overrides.resolve("dqn_homing", {"adaptive_lr": False, "learner.lr": 1e-3})
    assert float(hyper.learner.lr) == pytest.approx(1e-3)


def test_a_value_made_inert_is_refused_only_as_a_swept_axis():
    spec = {"preset": "facing_3a_eps0.1", "overrides": {"learner.eps_l_after": 0.1}}
    plan(parse_spec(spec))  # a fixed override stating the (unreached) rate is allowed
    spec = {"preset": "facing_3a_eps0.1", "axes": {"grid": {"learner.eps_l_after": [0.1, 0.01]}}}
    with pytest.raises(UserError, match="n_b = 1e\\+30 is never reached"):
        plan(parse_spec(spec))


def test_a_learner_without_lr_reports_none():
    trainer = overrides.resolve("facing")[0]
    assert trainer.learner_contract.names.lr is None
    carry = trainer.init(jnp.zeros(2, jnp.uint32), trainer.default_hyper())
    assert carry.lr is None


def test_a_static_key_the_trainer_never_reads_is_refused():
    # DSOM-Q learns online from a fixed set: no replay ring, no minibatch
    with pytest.raises(UserError, match="static key 'batch_size' does not act: batch_size is "
                                        "read only with a replay ring"):  # fmt: skip
        overrides.resolve("facing", {"batch_size": 64})
    with pytest.raises(UserError, match="static key 'resample_pool' does not act"):
        plan(parse_spec({"preset": "dqn_homing", "overrides": {"resample_pool": 1}}))
    with pytest.raises(UserError, match="static key 'train.learning_starts' does not act"):
        overrides.resolve("generic", {"learner.name": "dsom_q", "task.name": "facing_table",
                                      "train.learning_starts": 10})  # fmt: skip


def test_a_growth_point_the_run_never_reaches_is_refused():
    # the quickstart's developmental case grows at n_b = 5000: a 5,000-iteration run never
    # reaches it and would repeat "3 actions" under another name
    spec = parse_spec("train/sweeps/quickstart.toml")
    spec.overrides["n_iterations"] = 5000
    with pytest.raises(UserError, match="learner.n_b = 5000 is at or past this run's 5,000"):
        plan(spec)
    spec.overrides["n_iterations"] = 6000  # 1,000 iterations after growth: it acts
    groups, records = plan(spec)
    assert {r["hyper"]["learner.n_b"] for r in records} == {0.0, 5000.0, 1e30}
    with pytest.raises(UserError, match="learner.n_b = 30000 is at or past"):
        overrides.resolve("facing", {"n_iterations": 20000, "learner.n_b": 30000.0})
    overrides.resolve("facing", {"n_iterations": 20000, "learner.n_b": 1e30})  # "never": fine
