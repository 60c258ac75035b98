"""Text outputs: the progress bar, the spec TOML writer, the summary table, map hulls."""

import io
import tomllib

import numpy as np

from homing_jax.io.images import _hull
from homing_jax.io.progress import ProgressBar
from homing_jax.io.results import format_table, to_toml


def test_progress_eta_from_the_second_update_and_plain_lines_off_a_terminal():
    stream = io.StringIO()
    bar = ProgressBar(4, "g0", iterations_per_step=100, stream=stream, log_every_s=0.0)
    bar.update(1, env_steps=1000.0)
    first = stream.getvalue()
    assert "1/4" in first and "it/s" in first and "env-steps/s" in first and "ETA" not in first
    bar.update(3, env_steps=3000.0)
    bar.close()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 2 and "4/4" in lines[1] and "ETA 00:00" in lines[1]
    assert "\x1b" not in stream.getvalue() and "\r" not in stream.getvalue()


def test_progress_logs_at_most_every_interval_and_quiet_prints_nothing():
    stream = io.StringIO()
    bar = ProgressBar(3, "g1", stream=stream, log_every_s=1e9)
    for _ in range(3):
        bar.update(1)
    bar.close()
    assert [line.split()[2] for line in stream.getvalue().splitlines()] == ["1/3", "3/3"]
    quiet = io.StringIO()
    bar = ProgressBar(2, quiet=True, stream=quiet)
    bar.update(2)
    bar.close()
    assert quiet.getvalue() == ""


def test_to_toml_round_trips_a_spec():
    spec = {
        "name": "s",
        "seeds": 2,
        "imports": [],
        "overrides": {"n_envs": 16, "learner.eps_l_after": 0.1, "reward": "simple"},
        "axes": {
            "grid": {"learner.n_b": [0.0, 5000.0, 1e12]},
            "random": {"count": 4, "learner.lr": {"log_uniform": [3e-5, 3e-3]}},
            "cases": [{"scene": "room8"}, {"scene": "house", "n_envs": 8}],
        },
    }
    assert tomllib.loads(to_toml(spec)) == spec


def test_format_table_is_plain_right_aligned_text():
    rows = [{"config_id": 0, "level": 0.123456, "tag": "[bold]x"}, {"config_id": 12, "level": 1.0}]
    lines = format_table(rows, ["config_id", "level", "tag"]).splitlines()
    assert lines[0].split() == ["config_id", "level", "tag"]
    assert lines[1].split() == ["0", "0.1235", "[bold]x"]  # not read as markup
    assert lines[2].split() == ["12", "1"]
    assert len({len(line) for line in lines[:2]}) == 1 and "\x1b" not in "".join(lines)


def test_hull_is_counter_clockwise_and_handles_segments():
    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [1, 0.5]], float)
    h = _hull(pts)
    x, y = h[:, 0], h[:, 1]
    assert len(h) == 4 and 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0.99
    seg = _hull(np.array([[0, 0], [2, 2], [1, 1]], float))
    np.testing.assert_array_equal(seg, [[0, 0], [2, 2]])
