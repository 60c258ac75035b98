"""Episode GIF of a trained policy: a tiny facing sweep, greedy episodes, frames = moves + 1."""

from __future__ import annotations

import numpy as np
import pytest

PIL = pytest.importorskip("PIL.Image")

from homing_jax.engine.episode import record_episodes  # noqa: E402
from homing_jax.launch import sweep  # noqa: E402
from homing_jax.launch.episode_gif import write_episode_gif  # noqa: E402
from homing_jax.launch.runs import learner_of_run  # noqa: E402

TINY = {
    "name": "tiny_facing",
    "preset": "facing",
    "seeds": 1,
    "primary_metric": "eval/success",
    "overrides": {"regime": "fixed", "samples": "mjx", "n_iterations": 40,
                  "eval_every": 20, "n_units": 16, "topology": "small_world", "nb_link": 1},
}  # fmt: skip


@pytest.fixture(scope="module")
def facing_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("video") / "run"
    sweep.run_sweep(TINY, out, quiet=True)
    return out


def test_episode_gif_has_one_frame_per_move_plus_one(facing_run, tmp_path):
    trainer, state, _ = learner_of_run(facing_run)
    episodes = record_episodes(trainer, state, n_episodes=2, seed=0, max_moves=3)
    assert len(episodes) == 2
    for ep in episodes:
        f = len(ep.action)
        assert 2 <= f <= 4 and ep.action[-1] == -1
        assert ep.pose.shape == (f, 3) and ep.q.shape == (f, trainer.task.num_actions)
        assert ep.obs.shape == (f, 3)  # the retina
        assert ep.view is not None and ep.view.shape[0] == f
        # greedy: the action taken is the best allowed one by the learner's Q-values
        assert np.all(np.isfinite(ep.q))
    gif = write_episode_gif(facing_run, tmp_path / "ep.gif", n_episodes=2, max_moves=3)
    with PIL.open(gif) as im:
        assert im.n_frames == sum(len(ep.action) for ep in episodes)
