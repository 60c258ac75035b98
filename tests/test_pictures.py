"""What the pictures draw: rollout.png's per-episode sampled targets, the reference level on
curves.png (declared by the task or preset, never by the plotting code)."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from sensor_helpers import QUICK

N, T = 3, 14


@pytest.fixture(scope="module")
def short_rollout():
    from homing_jax.engine.rollout import make_rollout
    from homing_jax.tasks.homing import make_homing

    env = make_homing("room8", obs="state", reward="simple", max_steps=3)  # 3 or 4 episodes
    hyper, model = env.default_hyper(), env.scene.mjx_model
    key = jax.random.PRNGKey(1)
    fn = make_rollout(env, N, T).lower(key, hyper, model).compile(QUICK)
    tss, poses, targets = jax.device_get(fn(key, hyper, model))
    return env, tss, np.asarray(poses), np.asarray(targets)


def test_rollout_targets_are_the_tasks_sampled_targets(short_rollout):
    env, tss, poses, targets = short_rollout
    assert poses.shape == (T + 1, N, 3) and targets.shape == (T + 1, N, 2)
    # the distance the task judged after each real move is the one from the recorded target
    real = ~(np.asarray(tss.first) & ~np.asarray(tss.done))
    dist = np.linalg.norm(poses[1:, :, :2] - targets[1:], axis=-1)
    judged = np.asarray(tss.metrics["target_distance_m"])
    np.testing.assert_allclose(dist[real], judged[real], atol=1e-5)
    # targets are spawn sites, constant within an episode, resampled between episodes
    from homing_jax.io.plots import episode_segments

    sites = np.asarray(env.scene.info.spawn_xy)
    per_episode = []
    for i in range(N):
        for a, b in episode_segments(np.asarray(tss.first)[:, i], T + 1):
            np.testing.assert_array_equal(
                targets[a:b, i], np.repeat(targets[a : a + 1, i], b - a, 0)
            )
            assert np.min(np.linalg.norm(sites - targets[a, i], axis=-1)) < 1e-5
            per_episode.append(targets[a, i])
    assert len(per_episode) >= 3 * N
    assert len(np.unique(np.round(per_episode, 4), axis=0)) >= 3  # sampled, not one spot


def test_rollout_png_draws_each_episodes_sampled_target(short_rollout, tmp_path):
    from homing_jax.io.plots import _plt, episode_segments, plot_trajectories, trajectory_figure

    env, tss, poses, targets = short_rollout
    first, done = np.asarray(tss.first), np.asarray(tss.done)
    fig = trajectory_figure(env.scene, poses, done, "t", first=first, targets=targets)
    drawn = [p.center for p in fig.axes[0].patches if p.get_gid() == "target"]
    want = [targets[a, i] for i in range(N) for a, _ in episode_segments(first[:, i], T + 1)]
    assert len(drawn) == len(want)
    np.testing.assert_allclose(np.asarray(drawn), np.asarray(want), atol=1e-6)
    # the model's own (fixed) target geom is not drawn when the sampled ones are
    n_obstacles = len(env.scene.info.obstacle_geoms)
    assert len(fig.axes[0].patches) == n_obstacles + len(want)
    _plt().close(fig)
    png = plot_trajectories(
        tmp_path / "r.png", env.scene, poses, done, first=first, targets=targets
    )
    assert png.stat().st_size > 1000


def test_curves_draw_each_reference_level_as_a_labelled_line():
    from homing_jax.contract import ReferenceLevel
    from homing_jax.io.summary import curves_figure

    x = np.arange(1, 6) * 100.0
    y = np.linspace(0, 0.5, 10).reshape(2, 5)
    refs = [
        ReferenceLevel(0.63, "report Table 2", ("success_rate",)),
        ReferenceLevel(1.0, "report Table 1", ("success_rate",)),
    ]
    fig = curves_figure([("config 0", x, y)], "success_rate", refs)
    ax = fig.axes[0]
    lines = [ln for ln in ax.get_lines() if ln.get_gid() == "reference"]
    assert [float(np.unique(ln.get_ydata())[0]) for ln in lines] == [0.63, 1.0]
    assert all(len(np.unique(ln.get_ydata())) == 1 for ln in lines)  # horizontal
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == ["config 0", "report Table 2 (0.63)", "report Table 1 (1.00)"]
    assert ax.get_ylabel().startswith("success rate")
    # no reference: no such line
    fig = curves_figure([("config 0", x, y)], "success_rate")
    assert not [ln for ln in fig.axes[0].get_lines() if ln.get_gid() == "reference"]


def test_reference_levels_are_declared_by_the_task_or_preset_for_their_metric_only():
    from homing_jax.contract import ContractError, reference_levels
    from homing_jax.experiments.facing.table import FacingTableEnv
    from homing_jax.experiments.homing import presets as dqn_presets
    from homing_jax.tasks.facing import FacingTask

    for task_cls in (FacingTask, FacingTableEnv):
        refs = reference_levels(type("T", (), {"task": task_cls})(), "eval/success")
        assert [r.value for r in refs] == [0.138, 0.39]
        assert reference_levels(type("T", (), {"task": task_cls})(), "loss") == ()
    t1, _ = dqn_presets.table1()
    t2, _ = dqn_presets.table2()
    assert [r.value for r in reference_levels(t1, "success_rate")] == [1.0]
    assert [r.value for r in reference_levels(t2, "eval/success")] == [0.63]
    assert reference_levels(t1, "episode_return") == ()  # another scale: never drawn
    moved, _ = dqn_presets.table1(scene="room10_partitions")
    assert reference_levels(moved, "success_rate") == ()  # not the report's room
    plain, _ = dqn_presets.generic()
    assert reference_levels(plain, "success_rate") == ()
    bad = type("T", (), {"reference_levels": (0.5,)})()
    with pytest.raises(ContractError, match="ReferenceLevel"):
        reference_levels(bad, "success_rate")


def test_homing_actions_are_named_by_their_motion(homing_env):
    from homing_jax.tasks.actions import action_names, describe_action

    steer5 = ("fwd right 0.6", "fwd right 0.3", "fwd", "fwd left 0.3", "fwd left 0.6")
    assert homing_env.action_names == steer5
    assert action_names("basic") == ("fwd", "back", "turn left 0.6", "turn right 0.6", "stop")
    assert describe_action(-1.0, 0.25) == "back left 0.25"
    assert len(homing_env.action_names) == homing_env.num_actions


def test_curve_labels_name_the_grid_and_pool_the_data_sets(tmp_path, monkeypatch):
    # two cases x a sigma grid x two data sets: a label names the case and the grid value (not
    # the case's own keys), and the curves pool the data sets like seeds
    import json

    from homing_jax.io.results import SweepResults

    configs, cid = [], 0
    for case, n_b in (("5 actions", 0.0), ("3 actions", 1e30)):
        for sigma in (0.15, 0.02):
            for data in (0, 1):
                ov = {"case": case, "learner.n_b": n_b, "learner.sigma": sigma, "data.index": data}
                configs.append({"config_id": cid, "group": 0, "overrides": ov, "hyper": {}})
                cid += 1
    (tmp_path / "configs.json").write_text(json.dumps({"configs": configs, "runs": []}))
    (tmp_path / "spec.toml").write_text('name = "t"\npreset = "facing"\n')
    res = SweepResults(tmp_path, complete=False)
    row = {"config_id": 0, **configs[0]["overrides"]}
    assert res.label(row) == "5 actions, learner.sigma=0.15, data.index=0"
    assert res.label(row, drop=("data.index",)) == "5 actions, learner.sigma=0.15"

    # write_summary draws one curve per setting, its runs pooled over the data sets
    import numpy as np

    from homing_jax.io import run_outputs

    class Fake:
        varying_keys = res.varying_keys
        summary = [{"config_id": c["config_id"], "group": 0, **c["overrides"]} for c in configs]
        metrics = {
            c["config_id"]: {"eval/success": np.full((3, 4), float(c["config_id"]))}
            for c in configs
        }

        def label(self, row, drop=()):
            return res.label(row, drop)

        def group_info(self, g):
            return {"iterations_per_chunk": 10, "n_chunks": 4}

    drawn = {}

    def capture(path, curves, *a, **k):
        drawn.update({label: y for label, _, y in curves})

    monkeypatch.setattr(run_outputs, "plot_curves", capture)
    run_outputs.write_summary(tmp_path, Fake(), "eval/success")
    assert len(drawn) == 4 and drawn["3 actions, learner.sigma=0.02"].shape == (6, 4)
    np.testing.assert_array_equal(np.unique(drawn["5 actions, learner.sigma=0.15"]), [0.0, 1.0])
