"""A run directory's greedy episodes as an animated GIF (``homing-jax episode``).

    write_episode_gif(run_dir, "episode.gif", n_episodes=2)          # the run's best learner

The episodes are recorded by :func:`homing_jax.engine.episode.record_episodes`; this module
finds the run's learner and the hyper its sweep gave it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from homing_jax.engine.episode import episode_task, record_episodes
from homing_jax.engine.loop import as_arrays
from homing_jax.io import results
from homing_jax.launch.runs import learner_of_run
from homing_jax.launch.sweep_plan import plan
from homing_jax.launch.sweep_spec import parse_spec


def config_words(run_dir: str | Path, config: int) -> str:
    """`` (key=value, ...)``: what a config of a run directory overrides ('' for none)."""
    res = results.SweepResults(run_dir, complete=False)
    row = next((r for r in res.summary if int(r["config_id"]) == config), None)
    words = res.label(row) if row is not None else ""
    return f" ({words})" if words and words != f"config {config}" and len(words) < 90 else ""


def config_hyper(run_dir: str | Path, config: int) -> Any:
    """The ``TrainHyper`` a run directory's sweep gave ``config`` (host arrays)."""
    spec = parse_spec(results.SweepResults(run_dir, complete=False).spec)
    groups, _ = plan(spec)
    g = next(g for g in groups if config in g.config_ids)
    return as_arrays(g.hypers[g.config_ids.index(config)], on_host=True)


def retina_panel(task: Any) -> dict[str, Any]:
    """``EpisodeScene`` fields that draw what a retina-reading learner reads (the facing task:
    its stripes as coloured cells, outlined on the camera frame); empty for other tasks."""
    import colorsys

    import numpy as np

    from homing_jax.sensors.retina import stripe_weights

    retina = getattr(getattr(task, "static", None), "retina", None)
    camera = getattr(task, "camera", None)
    if retina is None or camera is None:
        return {}
    deg = retina.units == "deg"
    labels = [f"{p:+g}\N{DEGREE SIGN}" if deg else f"{p:g}" for p in retina.positions]
    w = stripe_weights(retina, int(camera.static.width))
    cols = [tuple(int(c) for c in np.nonzero(row)[0][[0, -1]]) for row in w]
    lo, hi = retina.hue_deg
    hue = (0.5 * (lo + hi) if lo <= hi else 0.5 * (lo + hi + 360.0)) % 360.0
    colour = "blue" if 200.0 <= hue <= 260.0 else f"hue {lo:g}-{hi:g} deg"
    return {
        "obs_labels": labels,
        "obs_order": sorted(range(len(cols)), key=lambda d: cols[d][0]),  # left to right
        "obs_rgb": colorsys.hsv_to_rgb(hue / 360.0, 1.0, 0.9),
        "obs_columns": cols,
        "obs_title": f"what the learner reads:\n{len(labels)} stripes (ratio of {colour} pixels)",
    }


def read_dims(learner_state: Any) -> Any:
    """Which observation dims a learner reads yet: a DSOM map's active inputs (DSOM-Q with
    perceptual growth masks the outer stripes until ``n_p``), else None (all of them)."""
    import numpy as np

    active = getattr(getattr(learner_state, "dsom", None), "active", None)
    return None if active is None else np.asarray(active) > 0


def write_episode_gif(
    run_dir: str | Path,
    out_path: str | Path,
    n_episodes: int = 2,
    *,
    config: int | None = None,
    seed: int | None = None,
    episode_seed: int = 0,
    max_moves: int | None = None,
    fps: float = 4.0,
    say: Any = None,
) -> Path:
    """An animated GIF of greedy episodes of a run's trained learner.

    Args:
        run_dir: a sweep's run directory.
        out_path: the GIF to write.
        n_episodes: episodes, one after the other in the GIF.
        config, seed: which run (default: the best config's best seed, as ``learner_of_run``).
        episode_seed: PRNG seed of the episodes' spawns.
        max_moves: moves at most per episode (default the task's ``max_steps``).
        fps: frames per second.
        say: called with a line before each long step (which run, what compiles).

    Returns:
        The path written; the GIF has ``moves + 1`` frames per episode.
    """
    from homing_jax.io.video import EpisodeScene, write_gif

    trainer, state, (cfg, sd) = learner_of_run(run_dir, config, seed, who="video")
    hyper = config_hyper(run_dir, cfg)
    names = getattr(trainer.task, "action_names", None)
    filmed = f"config {cfg}{config_words(run_dir, cfg)}, seed {sd}"
    if say is not None:
        acts = ", ".join(names) if names else f"{trainer.task.num_actions} actions"
        say(
            f"filming {filmed} of {run_dir} ({acts}): compiling and running "
            f"{n_episodes} greedy episode(s) ..."
        )
    episodes = record_episodes(trainer, state, n_episodes, episode_seed, hyper, max_moves)
    if say is not None:
        say("drawing the frames ...")
    task = episode_task(trainer)[0]
    meta = EpisodeScene(
        mj_model=task.scene.mj_model,
        info=task.scene.info,
        action_names=names,
        title=f"{Path(run_dir).name}: {filmed} (greedy)",
        **retina_panel(task),
    )
    if meta.obs_labels is not None:
        read = read_dims(state)
        meta.obs_read = None if read is None or len(read) != len(meta.obs_labels) else read
    return write_gif(out_path, meta, episodes, fps=fps, say=say)
