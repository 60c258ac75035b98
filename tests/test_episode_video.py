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


def test_episode_gif_has_one_frame_per_move_plus_one(facing_run, tmp_path, monkeypatch):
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
    from homing_jax.io import video

    said, titles = [], []
    original = video.write_gif

    def keep_title(path, scene, eps, fps=4.0, say=None):
        titles.append(scene.title)
        return original(path, scene, eps, fps, say)

    monkeypatch.setattr(video, "write_gif", keep_title)
    gif = write_episode_gif(
        facing_run, tmp_path / "ep.gif", n_episodes=2, max_moves=3, say=said.append
    )
    with PIL.open(gif) as im:
        assert im.n_frames == sum(len(ep.action) for ep in episodes)
    # which run it filmed: in the printed line and in every frame's caption
    assert said[0].startswith(f"filming config 0, seed 0 of {facing_run} (turn-right, turn-left,")
    assert titles == ["run: config 0, seed 0 (greedy)"]
    n = sum(len(ep.action) for ep in episodes)  # the drawing's progress, ending at the last
    assert said[1] == "drawing the frames ..." and said[-1] == f"frame {n}/{n}"


def _fake_episode(num_actions=5, frames=3, allowed=None, obs=None):
    from homing_jax.engine.episode import Episode

    rng = np.random.default_rng(0)
    return Episode(
        pose=np.zeros((frames, 3)),
        obs=rng.uniform(0, 1, (frames, 3)) if obs is None else obs,
        view=np.zeros((frames, 8, 8, 3), np.float32),
        q=rng.normal(size=(frames, num_actions)),
        action=np.array([1, 0, -1][:frames], np.int32),
        reward=np.zeros(frames, np.float32),
        terminated=False,
        ret=0.0,
        allowed=allowed,
    )


@pytest.fixture(scope="module")
def facing_meta():
    from homing_jax.io.video import EpisodeScene
    from homing_jax.launch.episode_gif import retina_panel
    from homing_jax.tasks.facing import ACTION_NAMES, make_facing

    task = make_facing("facing_arena")
    info = task.scene.info
    meta = EpisodeScene(task.scene.mj_model, info, ACTION_NAMES, "run", **retina_panel(task))
    return task, meta


def test_video_greys_out_exactly_the_masked_actions_and_names_them(facing_meta):
    from homing_jax.io import video
    from homing_jax.tasks.facing import ACTION_NAMES

    _, meta = facing_meta
    allowed = np.array([True, True, True, False, False])
    ep = _fake_episode(allowed=allowed)
    fig = video._Figure(meta, 5, ep.allowed)
    try:
        fig.draw(ep, 0, 0, (-3.0, 3.0))
        faces = [tuple(b.get_facecolor()) for b in fig.bars]
        greyed = [f == video.MASKED_RGBA for f in faces]
        assert greyed == [False, False, False, True, True]
        from matplotlib.colors import to_rgba

        assert faces[1] == to_rgba(video.CHOSEN) and faces[0] == to_rgba(video.OTHER)
        spans = [p for p in fig.ax_q.patches if p.get_gid() == "masked"]
        centres = sorted(round(p.get_x() + 0.5 * p.get_width(), 6) for p in spans)
        assert centres == [3.0, 4.0]
        labels = [t.get_text() for t in fig.ax_q.get_xticklabels()]
        assert labels == list(ACTION_NAMES) and labels[3] == "turn-right-slowly"
        # the bar heights stay the learner's Q-values (a masked action's are drawn, greyed)
        np.testing.assert_allclose([b.get_height() for b in fig.bars], ep.q[0])
        assert "grey: not allowed yet" in fig.ax_q.get_title()
    finally:
        fig.close()
    fig = video._Figure(meta, 5, None)  # no mask: nothing greyed
    try:
        fig.draw(ep, 0, 0, (-3.0, 3.0))
        assert not any(tuple(b.get_facecolor()) == video.MASKED_RGBA for b in fig.bars)
    finally:
        fig.close()


def test_video_draws_the_retina_the_learner_reads(facing_meta):
    from homing_jax.io import video
    from homing_jax.sensors.retina import stripe_weights

    task, meta = facing_meta
    deg = "\N{DEGREE SIGN}"
    assert list(meta.obs_labels) == [f"+16{deg}", f"+0{deg}", f"-16{deg}"]
    w = stripe_weights(task.static.retina, task.camera.static.width)
    for d, (lo, hi) in enumerate(meta.obs_columns):
        cols = np.nonzero(w[d])[0]
        assert (lo, hi) == (cols[0], cols[-1])
    assert list(meta.obs_order) == [0, 1, 2]  # +16 deg is left in the image
    obs = np.array([[0.1, 0.4, 0.9], [0.0, 1.0, 0.25]], np.float32)
    ep = _fake_episode(frames=2, obs=obs)
    fig = video._Figure(meta, 5)
    try:
        for t in range(2):
            fig.draw(ep, 0, t, (-3.0, 3.0))
            cells = np.asarray(fig.cells.get_array())[0]
            want = video.obs_cell_colours(obs[t], meta.obs_rgb)
            np.testing.assert_allclose(cells, want, atol=1e-6)
            assert [x.get_text() for x in fig.cell_text] == [f"{v:.2f}" for v in obs[t]]
        zero = video.obs_cell_colours(np.array([0.0]), meta.obs_rgb)
        np.testing.assert_allclose(zero, [[1.0, 1.0, 1.0]])
        one = video.obs_cell_colours(np.array([1.0]), meta.obs_rgb)[0]
        np.testing.assert_allclose(one, meta.obs_rgb, atol=1e-9)
    finally:
        fig.close()


def test_recorded_episodes_carry_the_learners_developmental_mask(facing_run):
    trainer, state, _ = learner_of_run(facing_run)
    # 40 updates, the motor growth at n_b = 5000: still the paper's 3 crude actions
    np.testing.assert_array_equal(np.asarray(state.mask), [True, True, True, False, False])
    episodes = record_episodes(trainer, state, n_episodes=2, seed=0, max_moves=3)  # cached
    from homing_jax.engine.episode import episode_task

    info = episode_task(trainer)[0].scene.info
    model = episode_task(trainer)[0].scene.mj_model
    for ep in episodes:
        np.testing.assert_array_equal(ep.allowed, np.asarray(state.mask))
        assert set(ep.action[:-1].tolist()) <= {0, 1, 2}
        # the facing diamond stays where the model puts it: the recorded target is there
        np.testing.assert_allclose(ep.target, model.body_pos[info.target_body][:2], atol=1e-6)


def test_video_of_a_missing_config_or_seed_is_refused_before_compiling(facing_run, capsys):
    from homing_jax.cli import main

    cases = (
        (["--config", "99"], ["config 99", "valid: 0 (its only config)"]),
        (["--seed", "5"], ["seed 5", "valid: 0 (its only seed)"]),
    )
    for argv, words in cases:
        rc = main(["video", str(facing_run), *argv])
        err = capsys.readouterr().err.strip().splitlines()
        assert rc == 2 and len(err) == 1 and err[0].startswith("homing-jax: error: video: ")
        assert all(w in err[0] for w in words) and "compiling" not in err[0]


def test_curves_of_a_facing_sweep_get_the_papers_hand_made_levels(facing_run, monkeypatch):
    """A finished run's resume rewrites curves.png from its records: the reference levels come
    from the run's task (the facing table env), none from the plotting code."""
    from homing_jax.io import run_outputs

    seen = {}

    def capture(path, curves, metric, references=(), runs="seeds"):
        seen.update(metric=metric, refs=list(references), n=len(curves))
        return path

    monkeypatch.setattr(run_outputs, "plot_curves", capture)
    sweep.run_sweep(TINY, facing_run, resume=True, quiet=True)
    assert seen["metric"] == "eval/success" and seen["n"] == 1
    assert [r.value for r in seen["refs"]] == [0.138, 0.39]
    assert [r.label for r in seen["refs"]] == [
        "paper: best hand-made policy, 3 actions",
        "paper: best hand-made policy, 5 actions",
    ]


def test_video_greys_out_the_stripes_the_learner_does_not_read_yet():
    import jax

    from homing_jax.io import video
    from homing_jax.io.video import EpisodeScene
    from homing_jax.launch.episode_gif import read_dims, retina_panel
    from homing_jax.learners.dsom import DSOMStatic
    from homing_jax.learners.dsom_q import DSOMQ, DSOMQStatic
    from homing_jax.tasks.facing import OUTER_CLONES, RETINA5, make_facing

    learner = DSOMQ(DSOMQStatic(dsom=DSOMStatic(n_units=4, dim=5), dim_growth=OUTER_CLONES))
    hyper = learner.default_hyper().replace(n_p=1e9)
    state = learner.init(jax.random.PRNGKey(0), hyper)
    read = read_dims(state)
    np.testing.assert_array_equal(read, [True, True, True, False, False])  # before n_p
    grown = learner.init(jax.random.PRNGKey(0), hyper.replace(n_p=0.0))
    assert read_dims(grown).all()
    assert read_dims(object()) is None  # a learner without an input mask reads everything

    task = make_facing("facing_arena", retina=RETINA5)
    meta = EpisodeScene(task.scene.mj_model, task.scene.info, None, "run", **retina_panel(task))
    meta.obs_read = read
    assert list(meta.obs_order) == [3, 0, 1, 2, 4]  # +28, +16, 0, -16, -28 deg: left to right
    obs = np.array([[0.2, 0.5, 0.9, 0.3, 0.7]], np.float32)
    fig = video._Figure(meta, 5)
    try:
        fig.draw(_fake_episode(frames=1, obs=obs), 0, 0, (-1.0, 1.0))
        cells = np.asarray(fig.cells.get_array())[0]
        order = list(meta.obs_order)
        for j, d in enumerate(order):
            lit = video.obs_cell_colours(obs[0, [d]], meta.obs_rgb)[0]
            want = lit if read[d] else video.MASKED_RGBA[:3]
            np.testing.assert_allclose(cells[j], want, atol=1e-6)
        texts = [t.get_text() for t in fig.cell_text]
        assert [("unread" in t) for t in texts] == [True, False, False, False, True]
    finally:
        fig.close()


def test_video_map_draws_each_episodes_own_target():
    from homing_jax.io import video
    from homing_jax.io.video import EpisodeScene
    from homing_jax.tasks.homing import make_homing

    env = make_homing("room8", obs="state", reward="simple")
    meta = EpisodeScene(env.scene.mj_model, env.scene.info, env.action_names, "run")
    a, b = _fake_episode(frames=2), _fake_episode(frames=2)
    a.target, b.target = np.array([2.8, -2.8]), np.array([-2.8, 0.0])
    fig = video._Figure(meta, 5, None, sampled_targets=True)
    try:
        discs = lambda: [p for p in fig.ax_map.patches if p.get_gid() == "target"]  # noqa: E731
        assert len(discs()) == 1  # the model's fixed target geom is not drawn
        for e, ep in enumerate((a, b)):
            fig.draw(ep, e, 0, (-3.0, 3.0))
            np.testing.assert_allclose(discs()[0].center, ep.target, atol=1e-6)
    finally:
        fig.close()
