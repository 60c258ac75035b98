"""The facing claims script's statistics (train/scripts/facing_claims.py): paired tests over
sample sets, the noise floor, verdicts."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[1] / "train" / "scripts" / "facing_claims.py"
_spec = importlib.util.spec_from_file_location("facing_claims", _PATH)
C = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(C)


def test_paired_over_sets_known_answer():
    b = np.zeros((4, 3))
    a = b + np.array([0.01, 0.02, 0.03, 0.04])[:, None]  # per-set differences, equal seeds
    t = C.paired(a, b)
    assert t["diff"] == pytest.approx(0.025)
    # t interval: 0.025 +- t_{0.975, 3} * sd / 2, sd = 0.0129
    assert t["ci"][1] - t["diff"] == pytest.approx(3.182 * 0.012910 / 2, rel=1e-3)
    assert t["sets_a_gt_b"] == 4 and t["p"] < 0.05
    assert C.verdict(t, ">") == "holds" and C.verdict(t, "<") == "does not hold"


def test_equivalence_verdict():
    tight = {"diff": 0.001, "ci": [-0.002, 0.004], "p": 0.5}
    assert C.verdict(tight, "=", level=0.1) == "holds"  # within +-0.01
    wide = {"diff": 0.001, "ci": [-0.02, 0.02], "p": 0.9}
    assert C.verdict(wide, "=", level=0.1) == "not decidable"
    apart = {"diff": 0.03, "ci": [0.02, 0.04], "p": 0.001}
    assert C.verdict(apart, "=", level=0.1) == "does not hold"


def test_policy_change_above_the_noise_floor():
    assert C.policy_change(0.03, 0.03) == 0.0
    assert C.policy_change(0.02, 0.03) == 0.0  # below the floor: no policy change measured
    assert C.policy_change(0.05, 0.03) == pytest.approx(np.sqrt(np.pi / 2 * 0.0016))


def test_noise_only_curves_sit_at_the_floor():
    # a constant policy tested with Bernoulli noise: jitter and floor measure the same noise
    rng = np.random.default_rng(0)
    p = 0.1
    y = rng.binomial(42, p, size=(10, 10, 60)) / 42
    r = rng.binomial(42, p, size=(10, 10, 60)) / 42
    j, f = C.jitter(y), C.floor(y, r)
    assert abs(j.mean() - f.mean()) < 0.002
    # E|X - X'| for two Binomial(42, 0.1) / 42 draws ~ sqrt(2 p (1 - p) / 42) sqrt(2 / pi)
    assert f.mean() == pytest.approx(np.sqrt(2 * p * (1 - p) / 42) * np.sqrt(2 / np.pi), rel=0.1)
    assert C.policy_change(j.mean(), f.mean()) < 0.2 * p
