"""Environment throughput, measured in one run against peers.

python benchmarks/env_throughput.py [--seconds 3] [--rounds 10] [--json out.json]

Every comparison alternates its contenders in ``--rounds`` rounds inside the same run (the
machine may be shared: only same-run ratios mean anything) and reports the median over rounds.

1. single env steps/s (gym.make, default wrappers, zero action) vs Gymnasium MuJoCo Walker2d-v5;
2. vector env steps/s (env steps x num_envs per second) for N = 16, 64, 256, against the core's
   own throughput: the same ``BatchEnv`` object (the vector env's engine) stepped entirely in
   Rust with ``BatchEnv.run_native``;
3. the walker's single-support chain (MODEL.md sections 2-3, Model B with the paper's PD) built
   in MuJoCo: a hinge at the stance toe, a slide joint along the stance leg, hinges for the swing
   leg, torso, neck and head, point masses as bodies with a tiny inertia. MuJoCo's joints are
   relative, our trunk/neck/head PD laws act on absolute angles with reactions on the proximal
   body, so every force of MODEL.md section 3 is computed from the state in a control callback
   (``mujoco.set_mjcb_control``, called at every RK4 stage) and applied as ``qfrc_applied`` in
   the relative coordinates. Validation: the same initial state integrated 0.4 s in MuJoCo (RK4,
   dt 20 us) and by a fine numpy RK4 of ``Walker.accelerations`` agree to ~1e-9. Equal accuracy:
   our RK4 error at 1 ms (from ``Walker.simulate(record=True)``) against the fine reference; the
   largest MuJoCo RK4 timestep whose error is no larger; then both are timed: MuJoCo with the
   Python callback, and MuJoCo's bare ``mj_step`` of the uncontrolled chain (a lower bound of its
   cost) against our core walking natively (``Walker.simulate``, sim-s per wall-s).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import headstab_gym  # noqa: F401
from headstab_gym._core import BatchEnv


def interleaved(fns: dict[str, Callable[[float], float]], seconds: float, rounds: int) -> dict:
    """Run each ``fn(budget_s) -> rate`` once per round, in turn; medians of rates and ratios.

    Returns ``{"rates": {name: [per round]}, "median": {name: rate}}``.
    """
    per = max(seconds / rounds, 0.05)
    rates: dict[str, list[float]] = {k: [] for k in fns}
    for f in fns.values():  # warm-up (caches, thread pool, limit cycle)
        f(min(per, 0.1))
    for _ in range(rounds):
        for k, f in fns.items():
            rates[k].append(f(per))
    return {"rates": rates, "median": {k: float(np.median(v)) for k, v in rates.items()}}


def median_ratio(res: dict, a: str, b: str) -> float:
    """Median over rounds of rate[a] / rate[b] (paired within each round)."""
    return float(np.median(np.array(res["rates"][a]) / np.array(res["rates"][b])))


def single_env_runner(env_id: str, **kw) -> Callable[[float], float]:
    env = gym.make(env_id, **kw)
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, dtype=np.float32)

    def run(seconds: float) -> float:
        steps, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            _, _, term, trunc, _ = env.step(a)
            steps += 1
            if term or trunc:
                env.reset()
        return steps / (time.perf_counter() - t0)

    return run


def vector_env(n: int, seconds: float, rounds: int, chunk: int = 20) -> dict:
    """Vector env vs the same engine stepped natively; env-steps per second.

    The two alternate every ``chunk`` env steps (a few ms), so both see the same load on a
    shared machine; each round sums its chunks, and the ratio is the median over rounds.
    """
    venv = gym.make_vec("HeadStabWalker-v0", num_envs=n, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    core: BatchEnv = venv.unwrapped.core
    a = np.zeros((n, 2), dtype=np.float32)
    step = venv.step
    rates: dict[str, list[float]] = {"vector_env": [], "core_native": []}
    per = max(2 * seconds / rounds, 0.05)
    for r in range(rounds + 1):  # round 0 is a warm-up
        t_py = t_nat = 0.0
        k = 0
        t_round = time.perf_counter()
        while time.perf_counter() - t_round < (0.1 if r == 0 else per):
            t0 = time.perf_counter()
            for _ in range(chunk):
                step(a)
            t1 = time.perf_counter()
            core.run_native(chunk, (0.0, 0.0))
            t2 = time.perf_counter()
            t_py += t1 - t0
            t_nat += t2 - t1
            k += chunk
        if r > 0:
            rates["vector_env"].append(k * n / t_py)
            rates["core_native"].append(k * n / t_nat)
    res = {"rates": rates, "median": {k: float(np.median(v)) for k, v in rates.items()}}
    res["ratio"] = median_ratio(res, "vector_env", "core_native")
    return res


# ---------------------------------------------------------------------------------------------
# MuJoCo chain of the walker in single support (MODEL.md sections 2-3, Model B, paper PD)

#: MODEL.md coordinates q = (phi, l_p, theta, alpha, gamma, beta) from MuJoCo's relative joint
#: coordinates qm = (phi, l_p - l_p0, theta, alpha - phi, gamma - alpha, beta - gamma):
#: q = T qm + (0, l_p0, 0, 0, 0, 0). By virtual work the generalized forces are Qm = T^T Q:
#: with Q = (-tau_t, f_toe, tau_hip, tau_t - tau_n, tau_n - tau_h, tau_h) (MODEL.md section 3)
#: this gives Qm = (0, f_toe, tau_hip, tau_t, tau_n, tau_h): the toe hinge is free, and each PD
#: torque, computed on absolute angles, acts on its own relative joint.
T_MJ = np.array(
    [
        [1, 0, 0, 0, 0, 0],
        [0, 1, 0, 0, 0, 0],
        [0, 0, 1, 0, 0, 0],
        [1, 0, 0, 1, 0, 0],
        [1, 0, 0, 1, 1, 0],
        [1, 0, 0, 1, 1, 1],
    ],
    dtype=float,
)
T_MJ_INV = np.linalg.inv(T_MJ)


def walker_mjcf(dt: float, tiny: float = 1e-9, integrator: str = "RK4") -> str:
    """MODEL.md section 2 geometry (x forward, z up). Hinges about +y turn z towards +x, so a
    joint angle u gives the direction e(u) = (sin u, cos u); the swing hinge turns about -y so
    that its angle theta puts the swing leg along d(theta - phi). Every point mass is a body's
    inertial with ``tiny`` rotational inertia (MuJoCo needs one; 1e-9 kg m^2 moves the state by
    ~1e-9 over 0.4 s, 1e-6 by ~1e-6: the effect is linear). Contact is off; no springs, dampers
    or actuators: all forces come from :func:`chain_forces` through ``qfrc_applied``."""
    from headstab_gym import WalkerParams

    p = WalkerParams()
    inertia = f'diaginertia="{tiny} {tiny} {tiny}"'
    return f"""
<mujoco model="headstab_chain">
  <option timestep="{dt}" gravity="0 0 -{p.g}" integrator="{integrator}">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="stance_leg">
      <joint name="phi" type="hinge" axis="0 1 0"/>
      <joint name="lp_minus_lp0" type="slide" axis="0 0 1"/>
      <inertial pos="0 0 {p.l_p0 - p.l_l}" mass="{p.m_l}" {inertia}/>
      <body name="swing_leg" pos="0 0 {p.l_p0}">
        <joint name="theta" type="hinge" axis="0 -1 0"/>
        <inertial pos="0 0 -{p.l_l}" mass="{p.m_l}" {inertia}/>
      </body>
      <body name="torso" pos="0 0 {p.l_p0}">
        <joint name="alpha_minus_phi" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 {p.l_t / 2}" mass="{p.m_t}" {inertia}/>
        <body name="neck" pos="0 0 {p.l_t}">
          <joint name="gamma_minus_alpha" type="hinge" axis="0 1 0"/>
          <inertial pos="0 0 {p.l_n / 2}" mass="{p.m_n}" {inertia}/>
          <body name="head" pos="0 0 {p.l_n}">
            <joint name="beta_minus_gamma" type="hinge" axis="0 1 0"/>
            <inertial pos="0 0 {p.l_h}" mass="{p.m_h}" {inertia}/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>"""


def chain_forces() -> Callable:
    """The MuJoCo control callback: MODEL.md section 3 forces as ``qfrc_applied`` (Qm)."""
    from headstab_gym import WalkerParams

    p = WalkerParams()
    kp_toe, kd_toe, kp_hip, kd_hip, th_r = p.k_toe_p, p.k_toe_d, p.k_hip_p, p.k_hip_d, p.theta_r
    kp_t, kd_t, kp_n, kd_n, kp_h, kd_h = p.k_t_p, p.k_t_d, p.k_n_p, p.k_n_d, p.k_h_p, p.k_h_d

    def cb(m, d) -> None:
        phi, s, th, ar, gr, br = d.qpos
        vphi, vs, vth, var, vgr, vbr = d.qvel
        al, val = phi + ar, vphi + var
        ga, vga = al + gr, val + vgr
        be, vbe = ga + br, vga + vbr
        f = -kp_toe * s - kd_toe * vs  # unilateral toe spring-damper
        d.qfrc_applied[:] = (
            0.0,
            f if f > 0.0 else 0.0,
            -kp_hip * (th - th_r) - kd_hip * vth,
            -kp_t * al - kd_t * val,
            -kp_n * ga - kd_n * vga,
            -kp_h * be - kd_h * vbe,
        )

    return cb


def rk4_reference(walker, q0: np.ndarray, qd0: np.ndarray, t: float, dt: float) -> np.ndarray:
    """Classic RK4 of ``Walker.accelerations`` in numpy; returns (q, qd) stacked."""
    f = walker.accelerations
    q, qd = q0.copy(), qd0.copy()
    for _ in range(int(round(t / dt))):
        k1a = f(q, qd)
        k2v = qd + 0.5 * dt * k1a
        k2a = f(q + 0.5 * dt * qd, k2v)
        k3v = qd + 0.5 * dt * k2a
        k3a = f(q + 0.5 * dt * k2v, k3v)
        k4v = qd + dt * k3a
        k4a = f(q + dt * k3v, k4v)
        q = q + dt / 6 * (qd + 2 * k2v + 2 * k3v + k4v)
        qd = qd + dt / 6 * (k1a + 2 * k2a + 2 * k3a + k4a)
    return np.concatenate([q, qd])


def mujoco_chain(seconds: float, rounds: int, t_sim: float = 0.4) -> dict | None:
    """Validate the MuJoCo chain against our dynamics, find equal accuracy, time both."""
    try:
        import mujoco
    except ImportError:
        return None
    from headstab_gym._core import Walker

    walker = Walker("B")
    dt_core = walker.params.dt
    tr = walker.simulate(1, record=True)["trajectory"]
    # initial state: the first recorded sample, 1 ms after the heel strike on the limit cycle
    i1 = int(round(t_sim / dt_core))
    assert abs(tr["t"][i1] - tr["t"][0] - t_sim) < 1e-9 and tr["step"][i1] == 0
    assert tr["f_toe"][: i1 + 1].min() > 0.0, "the toe force must not clamp in the window"
    q0, qd0 = tr["q"][0].copy(), tr["qd"][0].copy()
    core_1ms = np.concatenate([tr["q"][i1], tr["qd"][i1]])
    ref = rk4_reference(walker, q0, qd0, t_sim, 2e-5)
    ref_coarse = rk4_reference(walker, q0, qd0, t_sim, 4e-5)
    numpy_1ms = rk4_reference(walker, q0, qd0, t_sim, dt_core)
    cb = chain_forces()

    qm0 = T_MJ_INV @ (q0 - np.array([0.0, walker.params.l_p0, 0, 0, 0, 0]))
    qdm0 = T_MJ_INV @ qd0

    def start(d) -> None:
        d.time = 0.0
        d.qpos[:] = qm0
        d.qvel[:] = qdm0

    def make(dt: float, tiny: float = 1e-9):
        m = mujoco.MjModel.from_xml_string(walker_mjcf(dt, tiny))
        d = mujoco.MjData(m)
        start(d)
        return m, d

    def integrate(dt: float, tiny: float = 1e-9) -> np.ndarray:
        m, d = make(dt, tiny)
        mujoco.set_mjcb_control(cb)
        try:
            for _ in range(int(round(t_sim / dt))):
                mujoco.mj_step(m, d)
        finally:
            mujoco.set_mjcb_control(None)
        q = T_MJ @ d.qpos + np.array([0.0, walker.params.l_p0, 0, 0, 0, 0])
        return np.concatenate([q, T_MJ @ d.qvel])

    def err(x: np.ndarray) -> float:
        return float(np.max(np.abs(x - ref)))

    out: dict = {
        "t_sim": t_sim,
        "reference": "numpy RK4 of Walker.accelerations, dt 2e-5",
        "reference_self_check_vs_dt_4e-5": err(ref_coarse),
        "numpy_rk4_1ms_vs_core_1ms": float(np.max(np.abs(numpy_1ms - core_1ms))),
        "mujoco_fine_vs_reference": {},
        "core_rk4_1ms_err": err(core_1ms),
    }
    for tiny in (1e-9, 1e-6):
        out["mujoco_fine_vs_reference"][f"inertia_{tiny:g}"] = err(integrate(2e-5, tiny))
    # equal accuracy: the largest MuJoCo RK4 timestep whose error is not above our 1 ms error
    # (RK4 is affine-invariant and the coordinate change is linear, so expect 1 ms itself)
    errs = {}
    dt_eq = None
    for dt in (1.6e-3, 1.25e-3, 1e-3, 8e-4, 6.25e-4, 5e-4, 2.5e-4, 1.25e-4):
        errs[dt] = err(integrate(dt))
        if errs[dt] <= out["core_rk4_1ms_err"] * 1.01:
            dt_eq = dt
            break
    out["mujoco_rk4_err_by_dt"] = {f"{k:g}": v for k, v in errs.items()}
    out["mujoco_dt_equal_accuracy"] = dt_eq
    if dt_eq is None:
        return out
    n_steps = max(1, int(round(t_sim / dt_eq)))

    def mj_timed(controlled: bool) -> Callable[[float], float]:
        def run(budget: float) -> float:
            m, d = make(dt_eq)
            mujoco.set_mjcb_control(cb if controlled else None)
            sim, t0 = 0.0, time.perf_counter()
            try:
                while time.perf_counter() - t0 < budget:
                    start(d)
                    for _ in range(n_steps):
                        mujoco.mj_step(m, d)
                    sim += n_steps * dt_eq
            finally:
                mujoco.set_mjcb_control(None)
            return sim / (time.perf_counter() - t0)

        return run

    def core_native(budget: float) -> float:
        sim, t0 = 0.0, time.perf_counter()
        while time.perf_counter() - t0 < budget:
            r = walker.simulate(20)
            sim += float(r["time"][-1])
        return sim / (time.perf_counter() - t0)

    res = interleaved(
        {
            "core": core_native,
            "mujoco_callback": mj_timed(True),
            "mujoco_bare": mj_timed(False),
        },
        seconds,
        rounds,
    )
    out["sim_s_per_s"] = res["median"]
    out["rates"] = res["rates"]
    out["ratio_core_vs_mujoco_callback"] = median_ratio(res, "core", "mujoco_callback")
    out["ratio_core_vs_mujoco_bare"] = median_ratio(res, "core", "mujoco_bare")
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=3.0, help="time per contender, all rounds")
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--json", type=str, default=None, help="write the summary here")
    args = ap.parse_args()
    s, r = args.seconds, args.rounds
    summary: dict = {"seconds": s, "rounds": r}
    rows: list[tuple[str, float, str]] = []

    fns = {"HeadStabWalker-v0": single_env_runner("HeadStabWalker-v0")}
    try:
        fns["Walker2d-v5"] = single_env_runner("Walker2d-v5")
    except Exception as e:  # noqa: BLE001 - the peer is optional
        print(f"Walker2d-v5 unavailable: {e}")
    res = interleaved(fns, s, r)
    summary["single_env_steps_per_s"] = res["median"]
    for k, v in res["median"].items():
        print(f"single env {k:18s}: {v:10.0f} steps/s")
    if "Walker2d-v5" in fns:
        ratio = median_ratio(res, "HeadStabWalker-v0", "Walker2d-v5")
        print(f"ratio ours / Walker2d-v5: {ratio:.2f} (goal >= 3)")
        rows.append(("single env: HeadStabWalker-v0 / Walker2d-v5", ratio, ">= 3"))

    summary["vector_env"] = {}
    for n in (16, 64, 256):
        v = vector_env(n, s, r)
        summary["vector_env"][n] = v
        m = v["median"]
        print(
            f"vector env N={n:3d}: {m['vector_env']:10.0f} env-steps/s; core alone "
            f"{m['core_native']:10.0f}; ratio {v['ratio']:.3f} (goal >= 0.8)"
        )
        rows.append((f"vector env N={n} / BatchEnv.run_native", v["ratio"], ">= 0.8"))

    mj = mujoco_chain(s, r)
    summary["mujoco_chain"] = mj
    if mj is None:
        print("mujoco not installed (pip install 'headstab-gym[bench]'): skipped the chain")
    else:
        print(f"MuJoCo chain vs our dynamics, same initial state, {mj['t_sim']} s single support:")
        self_check = mj["reference_self_check_vs_dt_4e-5"]
        print(f"  reference: {mj['reference']} (vs dt 4e-5: {self_check:.1e})")
        print(f"  numpy RK4 1 ms vs core RK4 1 ms: {mj['numpy_rk4_1ms_vs_core_1ms']:.1e}")
        for k, e in mj["mujoco_fine_vs_reference"].items():
            print(f"  MuJoCo RK4 dt 2e-5 ({k}) vs reference: max |diff| {e:.1e}")
        print(f"  core RK4 1 ms error: {mj['core_rk4_1ms_err']:.2e}")
        for k, e in mj["mujoco_rk4_err_by_dt"].items():
            print(f"  MuJoCo RK4 dt {k} s error: {e:.2e}")
        if mj["mujoco_dt_equal_accuracy"] is not None:
            sp = mj["sim_s_per_s"]
            print(
                f"  at equal accuracy (MuJoCo dt {mj['mujoco_dt_equal_accuracy']:g} s): "
                f"core {sp['core']:.1f} sim-s/s (Walker.simulate, heel strikes included), "
                f"MuJoCo + Python callback {sp['mujoco_callback']:.1f}, "
                f"bare mj_step {sp['mujoco_bare']:.1f}"
            )
            rows.append(
                ("chain: core / MuJoCo with callback", mj["ratio_core_vs_mujoco_callback"], "")
            )
            rows.append(
                (
                    "chain: core / MuJoCo bare mj_step (lower bound)",
                    mj["ratio_core_vs_mujoco_bare"],
                    "",
                )
            )

    summary["ratios"] = {name: ratio for name, ratio, _ in rows}
    print("\nsummary (median over rounds of same-round ratios)")
    for name, ratio, goal in rows:
        print(f"  {name:50s} {ratio:8.3f}  {goal}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(summary, fh, indent=2, default=float)
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
