"""The plain progress line of a piped sweep: iterations and the primary metric, no empty env
steps for a data-set study."""

from types import SimpleNamespace

import numpy as np

from homing_jax.launch.budget import progress_line


def _group(per_chunk):
    return SimpleNamespace(index=0, trainer=SimpleNamespace(iterations_per_chunk=per_chunk))


def test_a_data_set_study_shows_iterations_and_its_metric(capsys):
    m = {
        "env_steps": np.zeros((3, 2)),
        "eval/success": np.array([[0.1, 0.2], [0.1, 0.4], [0, 0.3]]),
    }
    progress_line(_group(1000), 0, 2, 20, m, 3, quiet=False, spent=False, metric="eval/success")
    out = capsys.readouterr().out
    assert "chunk 2/20" in out and "iterations 2,000" in out
    assert "eval/success 0.3 [0.2, 0.4]" in out and "env_steps" not in out


def test_a_robot_run_keeps_env_steps_and_falls_back_to_success_rate(capsys):
    m = {"env_steps": np.array([[250.0, 500.0]]), "success_rate": np.array([[0.0, 0.5]])}
    progress_line(_group(250), 1, 2, 40, m, 1, quiet=False, spent=True, metric="eval/score")
    out = capsys.readouterr().out
    assert "env_steps 500 [500, 500]" in out and "success_rate 0.5 [0.5, 0.5]" in out
    assert "budget spent by every run: stopping" in out
    progress_line(_group(250), 1, 2, 40, m, 1, quiet=True, spent=False)
    assert capsys.readouterr().out == ""
