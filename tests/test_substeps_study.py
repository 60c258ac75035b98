"""The substep study (benchmarks/substeps.py): its settings reach the model, its checks match
tests/test_sim.py's tolerances. Cheap: no MJX program is compiled here."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "substeps.py"


@pytest.fixture(scope="module")
def study():
    spec = importlib.util.spec_from_file_location("substeps_study", _PATH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_apply_physics_sets_timestep_integrator_armature(study, room8):
    dofs = room8.info.wheel_qvel_adr
    m, mx = study.apply_physics(room8.mj_model, dofs, 12, "euler", 0.05)
    assert m.opt.timestep == pytest.approx(1 / 12) and float(mx.opt.timestep) == pytest.approx(
        1 / 12
    )
    assert int(mx.opt.integrator) == int(study.INTEGRATORS["euler"])
    np.testing.assert_allclose(np.asarray(mx.dof_armature)[list(dofs)], 0.05)
    # the scene's own model is untouched (today's physics)
    assert room8.mj_model.opt.timestep == pytest.approx(0.04)
    np.testing.assert_allclose(room8.mj_model.dof_armature[list(dofs)], 0.01)


def _poses(straight=1.2, turn=2.4, arc=-1.2, wall_x=3.88):
    """[case, move, (x, y, yaw)] poses whose last move has the given results."""
    p = np.zeros((len(study_cases()), 4, 3))
    p[0, -1] = (-2.0 + straight, 0.0, 0.0)
    p[1, :, 2] = np.linspace(turn / 4, turn, 4)
    p[2, :, 2] = np.linspace(arc / 4, arc, 4)
    p[2, -1, 1] = -0.5
    p[3, -1, 0] = wall_x
    return p


def study_cases():
    return ("straight", "turn", "arc", "wall", "open")


def test_drive_checks_use_the_sim_tests_tolerances(study):
    assert tuple(study.CASES) == study_cases()
    hit = np.array([False, False, False, True, False])
    ok = study.drive_checks(_poses(), hit)
    assert ok["straight_ok"] and ok["turn_ok"] and ok["arc_ok"] and ok["contact_ok"]
    assert study.drive_checks(_poses(straight=1.2 * 0.951), hit)["straight_ok"]
    assert not study.drive_checks(_poses(straight=1.2 * 0.949), hit)["straight_ok"]
    assert not study.drive_checks(_poses(turn=2.4 * 0.949), hit)["turn_ok"]
    assert not study.drive_checks(_poses(arc=-1.2 * 0.939), hit)["arc_ok"]
    assert not study.drive_checks(_poses(wall_x=3.84), hit)["contact_ok"]
    assert not study.drive_checks(_poses(), np.zeros(5, bool))["contact_ok"]  # no wall flag
    assert not study.drive_checks(_poses(), np.ones(5, bool))["contact_ok"]  # flag in the open
