"""The report scripts' arithmetic: cases split into specs, paired ablation statistics, and the
report's Success:Unsuccessful ratio of the batch table."""

import importlib.util
import json
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _script(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "train" / "scripts" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def test_split_cases_one_spec_per_case(tmp_path):
    split = _script("split_cases")
    spec = ROOT / "train" / "dqn_report_ablation.toml"
    paths = split.split(spec, tmp_path, {"seeds": 2})
    src = tomllib.loads(spec.read_text())
    assert len(paths) == len(src["axes"]["cases"]) == 9
    for p, case in zip(paths, src["axes"]["cases"], strict=True):
        one = tomllib.loads(p.read_text())
        assert one["axes"]["cases"] == [case] and one["seeds"] == 2
        assert one["name"] == p.stem and one["name"].startswith("dqn_report_ablation@")
        assert one["overrides"] == src["overrides"] and one["preset"] == src["preset"]
    with pytest.raises(SystemExit, match="no \\[\\[axes.cases\\]\\]"):
        split.split(ROOT / "train" / "dqn_room8_table1.toml", tmp_path, {})


def test_paired_statistics_known_answers():
    abl = _script("ablation_table")
    # every seed +0.1: mean 0.1, zero spread, and only the all-positive sign pattern (and its
    # mirror) is as extreme: p = 2 / 2^8
    r = abl.paired(np.full(8, 0.9), np.full(8, 0.8))
    assert r["diff"] == pytest.approx(0.1) and r["p"] == pytest.approx(2 / 256)
    assert r["lo"] == pytest.approx(0.1) and r["hi"] == pytest.approx(0.1)
    d = np.array([0.05, -0.02, 0.03, 0.0, 0.01, -0.01, 0.04, 0.02])
    r = abl.paired(d, np.zeros(8))
    half = 2.364624 * d.std(ddof=1) / np.sqrt(8)  # the 97.5 % quantile of t(7)
    assert r["lo"] == pytest.approx(d.mean() - half) and r["hi"] == pytest.approx(d.mean() + half)
    assert 0.05 < r["p"] < 0.5


def test_ablation_rows_from_eval_files(tmp_path):
    abl = _script("ablation_table")

    def write(case, succ):
        d = tmp_path / f"abl@{case}"
        (d / "metrics").mkdir(parents=True)
        (d / "metrics" / "index.json").write_text("{}")
        seeds = [{"success_rate": s, "collision_rate": 1 - s, "timeout_rate": 0.0, "spl": s / 2,
                  "episodes": 100.0} for s in succ]  # fmt: skip
        (d / "eval_room8.json").write_text(json.dumps([{"config_id": 0, "per_seed": seeds}]))

    write("report", [0.9, 0.8, 1.0, 0.9])
    write("project", [0.7, 0.7, 0.8, 0.6])
    s = abl.summarise(abl.read_cases(tmp_path, "abl", "room8"), "report")
    assert [r["case"] for r in s["rows"]] == ["report", "project"]
    assert s["rows"][0]["success_rate"]["mean"] == pytest.approx(0.9)
    vs = s["rows"][1]["vs_base"]["success_rate"]
    assert vs["diff"] == pytest.approx(-0.2) and vs["p"] == pytest.approx(2 / 16)
    assert s["noise_floor_success"] == pytest.approx(np.sqrt(0.9 * 0.1 / 400))
    assert "| project | 0.70 [0.60, 0.80]" in abl.table_md(s, "t")


def test_report_ratio_counts_collisions_over_the_first_episodes():
    rr = _script("report_runs")
    # one seed, 3 chunks of 40 / 40 / 40 episodes: successes 10, 20, 30; collisions 20, 10, 5
    eps = np.array([[40.0, 40.0, 40.0]])
    m = {"episodes_chunk": eps, "success_rate": np.array([[10, 20, 30]]) / eps,
         "collision_rate": np.array([[20, 10, 5]]) / eps}  # fmt: skip
    won, lost = rr.report_ratio(m, 100)  # the third chunk counts for 20 of its 40 episodes
    assert won == pytest.approx(10 + 20 + 15) and lost == pytest.approx(20 + 10 + 2.5)
