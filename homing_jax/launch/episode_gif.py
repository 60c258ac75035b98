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


def config_hyper(run_dir: str | Path, config: int) -> Any:
    """The ``TrainHyper`` a run directory's sweep gave ``config`` (host arrays)."""
    spec = parse_spec(results.SweepResults(run_dir, complete=False).spec)
    groups, _ = plan(spec)
    g = next(g for g in groups if config in g.config_ids)
    return as_arrays(g.hypers[g.config_ids.index(config)], on_host=True)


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

    trainer, state, (cfg, sd) = learner_of_run(run_dir, config, seed)
    hyper = config_hyper(run_dir, cfg)
    names = getattr(trainer.task, "action_names", None)
    if say is not None:
        acts = ", ".join(names) if names else f"{trainer.task.num_actions} actions"
        say(
            f"config {cfg}, seed {sd} of {run_dir} ({acts}): compiling and running "
            f"{n_episodes} greedy episode(s) ..."
        )
    episodes = record_episodes(trainer, state, n_episodes, episode_seed, hyper, max_moves)
    if say is not None:
        say("drawing the frames ...")
    scene = episode_task(trainer)[0].scene
    meta = EpisodeScene(
        mj_model=scene.mj_model,
        info=scene.info,
        action_names=names,
        title=f"{Path(run_dir).name}: config {cfg}, seed {sd} (greedy)",
    )
    return write_gif(out_path, meta, episodes, fps=fps)
