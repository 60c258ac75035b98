"""Substep study (issue 19): fewer, larger physics steps per 1-s move that keep the drive tests.

For each candidate physics setting (substeps per 1-s move, so timestep = 1 s / substeps;
integrator; wheel hinge armature) this script applies the setting to the loaded scene's
``mujoco.MjModel`` (no committed XML is edited), puts it into MJX and measures:

* the drive tests of ``tests/test_sim.py`` in room8, four 1-s moves each: straight 0.3 m/s
  from (-2, 0) covers 1.2 m within 5 % (|y| and |yaw| < 0.01, no contact); turn in place at
  0.6 rad/s gives 2.4 rad within 5 % (drift < 0.02 m); the arc (0.3 m/s, -0.3 rad/s) gives
  -1.2 rad within 6 % and bends right (y < -0.1); driving from x = 3 into the east wall sets
  the contact flag and stops at 3.85 < x < 3.91; driving from the origin does not;
* the facing task's turns: each of its 5 actions (``w = turn_gain * angle / 1 s`` for one move,
  then the task's 0.4 s zero-command settle) from yaw 0 in facing_arena, compared with today's
  setting (``turn_ok``: every turn within 2 % of today's, the stop within 0.1 deg);
* the CPU (or GPU) time of one move of a vmapped batch (``drive`` itself, jit, median of
  ``--repeats`` calls of ``--moves`` moves), with today's setting as the baseline in the same
  process.

The test measurements trace the substep count (``fori_loop``) and the timestep and armature
(model fields), so they compile once per (scene, integrator); only the timings compile per
setting. Prints one JSON object.

    python benchmarks/substeps.py                                  # CPU: 64 robots
    python benchmarks/substeps.py --n-envs 4096 16384 --repeats 5  # GPU
"""

from __future__ import annotations

import homing_jax

homing_jax.import_mjx_quietly()  # mujoco.mjx prints import notes: keep the JSON on stdout clean

import argparse
import copy
import json
import statistics
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from homing_jax.sim.robot import DriveHyper, DriveStatic, drive, pose, set_pose, wheel_speeds
from homing_jax.sim.scene import load_scene

INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}
BASELINE = (25, "implicitfast", 0.01)  # today's scenes: 0.04 s x 25, implicitfast, armature 0.01
DEFAULT_SUBSTEPS = (25, 20, 15, 12, 10, 8)
DEFAULT_ARMATURES = (0.01, 0.02, 0.05)
FACING_GAIN = 1.031  # FacingStatic.turn_gain (calibrated with today's physics)
FACING_ANGLES_DEG = (-34.0, 34.0, 0.0, -20.0, 20.0)  # facing.ACTION_ANGLES_DEG
FACING_SETTLE_S = 0.4  # FacingStatic.settle_substeps (10) x 0.04 s
FACING_REST_Z_M = -0.00136  # facing.REST_Z_M
# (x, y, yaw, v, w) of the room8 drive cases, as in tests/test_sim.py
CASES = {
    "straight": (-2.0, 0.0, 0.0, 0.3, 0.0),
    "turn": (0.0, 0.0, 0.0, 0.0, 0.6),
    "arc": (0.0, 0.0, 0.0, 0.3, -0.3),
    "wall": (3.0, 0.0, 0.0, 0.3, 0.0),
    "open": (0.0, 0.0, 0.0, 0.3, 0.0),
}


def apply_physics(
    m: mujoco.MjModel, wheel_dofs: tuple[int, int], substeps: int, integrator: str, armature: float
) -> tuple[mujoco.MjModel, mjx.Model]:
    """A copy of ``m`` with timestep ``1 / substeps`` s, the integrator and the wheel armature."""
    m = copy.copy(m)
    m.opt.timestep = 1.0 / substeps
    m.opt.integrator = INTEGRATORS[integrator]
    m.dof_armature[list(wheel_dofs)] = armature
    return m, mjx.put_model(m, impl="jax")


def _phases_runner(info, n_phases: int):
    """jit(vmap) over cases: hold ctrl ``i`` for ``n[i]`` substeps; pose after each phase, hit."""
    from homing_jax.sim.robot import bumper_contact

    def one(model, d, ctrls, counts):
        def phase(c, xs):
            d, hit = c
            ctrl, n = xs
            d = d.replace(ctrl=d.ctrl.at[jnp.asarray(info.actuators)].set(ctrl))

            def sub(_, c):
                d, hit = c
                d = mjx.step(model, d)
                return d, hit | bumper_contact(model, d, info)

            d, hit = jax.lax.fori_loop(0, n, sub, (d, hit))
            return (d, hit), pose(d, info)

        (_, hit), poses = jax.lax.scan(phase, (d, jnp.array(False)), (ctrls, counts))
        return poses, hit

    del n_phases  # the phase count is the leading axis of ctrls / counts
    return jax.jit(jax.vmap(one, (None, 0, 0, None)))


def _posed(model, info, starts, z0: float):
    d0 = mjx.make_data(model)

    def one(x, y, yaw):
        d = set_pose(d0, info, x, y, yaw, jnp.float32(z0))
        return mjx.kinematics(model, d)

    s = jnp.asarray(starts, jnp.float32)
    return jax.jit(jax.vmap(one))(s[:, 0], s[:, 1], s[:, 2])


def drive_checks(poses: np.ndarray, hit: np.ndarray) -> dict:
    """The drive tests' numbers and pass flags from [case, move, (x, y, yaw)] poses."""
    k = {name: i for i, name in enumerate(CASES)}
    s, t, a, w, o = (poses[k[n]] for n in ("straight", "turn", "arc", "wall", "open"))
    out = {
        "straight_m": float(s[-1, 0] + 2.0),
        "straight_y_m": float(s[-1, 1]),
        "straight_yaw_rad": float(s[-1, 2]),
        "turn_rad": float(np.unwrap(t[:, 2])[-1]),
        "turn_drift_m": float(np.hypot(t[-1, 0], t[-1, 1])),
        "arc_rad": float(np.unwrap(a[:, 2])[-1]),
        "arc_y_m": float(a[-1, 1]),
        "wall_hit": bool(hit[k["wall"]]),
        "wall_x_m": float(w[-1, 0]),
        "open_hit": bool(hit[k["open"]] or hit[k["straight"]]),
        "open_x_m": float(o[-1, 0]),
    }
    out["straight_ok"] = bool(
        abs(out["straight_m"] / 1.2 - 1.0) <= 0.05
        and abs(out["straight_y_m"]) < 0.01
        and abs(out["straight_yaw_rad"]) < 0.01
    )
    out["turn_ok"] = bool(abs(out["turn_rad"] / 2.4 - 1.0) <= 0.05 and out["turn_drift_m"] < 0.02)
    out["arc_ok"] = bool(abs(out["arc_rad"] / -1.2 - 1.0) <= 0.06 and out["arc_y_m"] < -0.1)
    out["contact_ok"] = bool(
        out["wall_hit"] and 3.85 < out["wall_x_m"] < 3.91 and not out["open_hit"]
    )
    return out


class Study:
    """Scenes and compiled measurement functions shared by every candidate."""

    def __init__(self):
        self.room = load_scene("room8")
        self.arena = load_scene("facing_arena")
        self.room_run = _phases_runner(self.room.info, 4)
        self.arena_run = _phases_runner(self.arena.info, 2)
        info = self.room.info
        ctrls = [wheel_speeds(c[3], c[4], info) for c in CASES.values()]
        self.room_ctrls = jnp.asarray(
            np.tile(np.asarray(ctrls)[:, None, :], (1, 4, 1)), jnp.float32
        )
        self.room_starts = [c[:3] for c in CASES.values()]
        ang = np.deg2rad(np.asarray(FACING_ANGLES_DEG))
        turn = np.stack(
            [np.asarray(wheel_speeds(0.0, FACING_GAIN * a, self.arena.info)) for a in ang]
        )
        self.arena_ctrls = jnp.asarray(np.stack([turn, 0.0 * turn], axis=1), jnp.float32)
        xy = self.arena.info.spawn_xy[0]
        self.arena_starts = [(xy[0], xy[1], 0.0)] * len(ang)

    def measure(self, substeps: int, integrator: str, armature: float) -> dict:
        """Drive-test numbers and facing turns (deg) of one setting."""
        room = apply_physics(
            self.room.mj_model, self.room.info.wheel_qvel_adr, substeps, integrator, armature
        )[1]
        d = _posed(room, self.room.info, self.room_starts, 0.0)
        counts = jnp.full((4,), substeps, jnp.int32)
        poses, hit = jax.tree.map(np.asarray, self.room_run(room, d, self.room_ctrls, counts))
        out = drive_checks(poses, hit)
        arena = apply_physics(
            self.arena.mj_model, self.arena.info.wheel_qvel_adr, substeps, integrator, armature
        )[1]
        d = _posed(arena, self.arena.info, self.arena_starts, FACING_REST_Z_M)
        settle = int(round(FACING_SETTLE_S * substeps))
        counts = jnp.asarray([substeps, settle], jnp.int32)
        poses, _ = self.arena_run(arena, d, self.arena_ctrls, counts)
        yaw = np.rad2deg(np.angle(np.exp(1j * np.asarray(poses)[:, -1, 2])))
        out["facing_turns_deg"] = [round(float(y), 3) for y in yaw]
        out["facing_settle_substeps"] = settle
        return out


def time_move(scene, substeps, integrator, armature, n_envs, moves, repeats) -> dict:
    """Compile time and median seconds per move of ``drive`` over ``n_envs`` vmapped robots."""
    info = scene.info
    model = apply_physics(scene.mj_model, info.wheel_qvel_adr, substeps, integrator, armature)[1]
    st, hy = DriveStatic(substeps=substeps), DriveHyper()
    key = jax.random.PRNGKey(0)
    kv, kw = jax.random.split(key)
    v = jax.random.uniform(kv, (n_envs,), minval=0.0, maxval=0.3)
    w = jax.random.uniform(kw, (n_envs,), minval=-0.6, maxval=0.6)
    # spread the robots over the spawn sites so some of them meet walls
    xy = np.resize(info.spawn_xy, (n_envs, 2))
    d0 = mjx.make_data(model)
    data = jax.vmap(lambda x, y: set_pose(d0, info, x, y, 0.0 * x, jnp.float32(0.0)))(
        jnp.asarray(xy[:, 0]), jnp.asarray(xy[:, 1])
    )

    @jax.jit
    def run(model, data, key):
        def move(d, k):
            d, hit = jax.vmap(drive, (0, None, 0, 0, 0, None, None, None))(
                jax.random.split(k, n_envs), model, d, v, w, info, st, hy
            )
            return d, hit.mean()

        return jax.lax.scan(move, data, jax.random.split(key, moves))

    t0 = time.perf_counter()
    jax.block_until_ready(run(model, data, key))
    compile_s = time.perf_counter() - t0
    times = []
    for i in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(run(model, data, jax.random.PRNGKey(i + 1)))
        times.append((time.perf_counter() - t0) / moves)
    return {"compile_s": round(compile_s, 2), "move_ms": round(1e3 * statistics.median(times), 3)}


def _label(s, integ, arm):
    return f"{1.0 / s:.4g}x{s} {integ} arm {arm:g}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--substeps", type=int, nargs="+", default=list(DEFAULT_SUBSTEPS))
    p.add_argument("--integrators", nargs="+", default=list(INTEGRATORS))
    p.add_argument("--armatures", type=float, nargs="+", default=list(DEFAULT_ARMATURES))
    p.add_argument("--n-envs", type=int, nargs="+", default=[64])
    p.add_argument("--moves", type=int, default=2, help="moves per timed call")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument(
        "--time",
        choices=("all", "passing", "none"),
        default="passing",
        help="which settings to time (the baseline always is)",
    )
    args = p.parse_args()
    study = Study()
    rows, base = [], study.measure(*BASELINE)
    for s in args.substeps:
        for integ in args.integrators:
            for arm in args.armatures:
                setting = (s, integ, arm)
                r = base if setting == BASELINE else study.measure(*setting)
                turns, ref = np.asarray(r["facing_turns_deg"]), np.asarray(base["facing_turns_deg"])
                moving = np.abs(ref) > 1.0
                rel = np.abs(turns[moving] / ref[moving] - 1.0)
                r = dict(r, facing_max_rel_dev=round(float(rel.max()), 4))
                r["facing_ok"] = bool(rel.max() <= 0.02 and np.all(np.abs(turns[~moving]) < 0.1))
                r["all_ok"] = all(r[k] for k in ("straight_ok", "turn_ok", "arc_ok", "contact_ok"))
                r["all_ok"] = r["all_ok"] and r["facing_ok"]
                rows.append(
                    {
                        "setting": _label(*setting),
                        "substeps": s,
                        "timestep_s": 1.0 / s,
                        "integrator": integ,
                        "armature": arm,
                        **r,
                    }
                )
    for row in rows:
        setting = (row["substeps"], row["integrator"], row["armature"])
        timed = args.time == "all" or (args.time == "passing" and row["all_ok"])
        row["timing"] = {}
        if timed or setting == BASELINE:
            for n in args.n_envs:
                row["timing"][str(n)] = time_move(study.room, *setting, n, args.moves, args.repeats)
    for n in args.n_envs:
        b = next(r for r in rows if r["setting"] == _label(*BASELINE))["timing"][str(n)]["move_ms"]
        for row in rows:
            if str(n) in row["timing"]:
                row["timing"][str(n)]["speedup_vs_baseline"] = round(
                    b / row["timing"][str(n)]["move_ms"], 2
                )
    dev = jax.devices()[0]
    print(
        json.dumps(
            {
                "benchmark": "substeps",
                "device": f"{dev.platform}:{dev.device_kind}",
                "versions": {"jax": jax.__version__, "mujoco": mujoco.__version__},
                "baseline": _label(*BASELINE),
                "args": vars(args),
                "results": rows,
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    jnp.zeros(())  # initialise the backend before timing
    main()
