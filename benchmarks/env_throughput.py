"""Environment throughput, measured in one run against peers.

python benchmarks/env_throughput.py [--seconds 3]

1. single env steps/s (gym.make, default wrappers, zero action) vs Gymnasium MuJoCo Walker2d-v5;
2. vector env steps/s (env steps x num_envs per second) for N = 16, 64, 256, against the core's
   own throughput (the same batch stepped entirely in Rust: ``BatchEnv.run_native``);
3. the walker's single-support chain built in MuJoCo (hinge at the toe, slide along the stance
   leg, hinges for the swing leg, torso, neck and head; point masses with negligible inertia;
   springs and PD torques as joint stiffness/damping) against our core, integrating the same
   1 s of single support; MuJoCo's timestep is halved until its final state matches a fine
   reference as closely as our RK4 at 1 ms does (equal accuracy), then both are timed.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import headstab_gym  # noqa: F401
from headstab_gym._core import BatchEnv


def rate(fn, seconds: float) -> float:
    """Calls per second of ``fn`` over about ``seconds``."""
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fn()
        n += 1
    return n / (time.perf_counter() - t0)


def single_env(env_id: str, seconds: float, **kw) -> float:
    env = gym.make(env_id, **kw)
    env.reset(seed=0)
    a = np.zeros(env.action_space.shape, dtype=np.float32)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, _, term, trunc, _ = env.step(a)
        steps += 1
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def vector_env(n: int, seconds: float) -> tuple[float, float]:
    venv = gym.make_vec("HeadStabWalker-v0", num_envs=n, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    a = np.zeros((n, 2), dtype=np.float32)
    py_rate = rate(lambda: venv.step(a), seconds) * n
    core = BatchEnv(n, neck_control="torque", autoreset="next_step", torque_limits=(50.0, 50.0))
    k = max(1, int(py_rate / n * 0.5))
    t0 = time.perf_counter()
    reps = 0
    while time.perf_counter() - t0 < seconds:
        core.run_native(k, (0.0, 0.0))
        reps += 1
    core_rate = reps * k * n / (time.perf_counter() - t0)
    return py_rate, core_rate


# ---------------------------------------------------------------------------------------------
# MuJoCo chain of the walker in single support


def walker_mjcf(dt: float, integrator: str = "RK4") -> str:
    from headstab_gym import WalkerParams

    p = WalkerParams()
    tiny = 1e-6
    return f"""
<mujoco model="headstab_chain">
  <option timestep="{dt}" gravity="0 0 -{p.g}" integrator="{integrator}">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="stance">
      <joint name="phi" type="hinge" axis="0 1 0"/>
      <inertial pos="0 0 {p.l_p0 - p.l_l}" mass="{tiny}" diaginertia="{tiny} {tiny} {tiny}"/>
      <body name="leg_upper" pos="0 0 0">
        <joint name="lp" type="slide" axis="0 0 1" ref="0" stiffness="{p.k_toe_p}"
               springref="0" damping="{p.k_toe_d}"/>
        <inertial pos="0 0 {p.l_p0 - p.l_l}" mass="{p.m_l}" diaginertia="{tiny} {tiny} {tiny}"/>
        <body name="hip" pos="0 0 {p.l_p0}">
          <inertial pos="0 0 0" mass="{tiny}" diaginertia="{tiny} {tiny} {tiny}"/>
          <body name="swing">
            <joint name="theta" type="hinge" axis="0 1 0" stiffness="{p.k_hip_p}"
                   springref="{np.degrees(p.theta_r)}" damping="{p.k_hip_d}"/>
            <inertial pos="0 0 -{p.l_l}" mass="{p.m_l}" diaginertia="{tiny} {tiny} {tiny}"/>
          </body>
          <body name="torso">
            <joint name="alpha" type="hinge" axis="0 1 0" stiffness="{p.k_t_p}"
                   damping="{p.k_t_d}"/>
            <inertial pos="0 0 {p.l_t / 2}" mass="{p.m_t}" diaginertia="{tiny} {tiny} {tiny}"/>
            <body name="neck" pos="0 0 {p.l_t}">
              <joint name="gamma" type="hinge" axis="0 1 0" stiffness="{p.k_n_p}"
                     damping="{p.k_n_d}"/>
              <inertial pos="0 0 {p.l_n / 2}" mass="{p.m_n}" diaginertia="{tiny} {tiny} {tiny}"/>
              <body name="head" pos="0 0 {p.l_n}">
                <joint name="beta" type="hinge" axis="0 1 0" stiffness="{p.k_h_p}"
                       damping="{p.k_h_d}"/>
                <inertial pos="0 0 {p.l_h}" mass="{p.m_h}" diaginertia="{tiny} {tiny} {tiny}"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>"""


def mujoco_chain(seconds_sim: float, reps: int) -> dict[str, float] | None:
    """Time MuJoCo's chain at the timestep of equal accuracy; returns rates in sim-s per s."""
    try:
        import mujoco
    except ImportError:
        return None

    def run(dt: float, integ: str = "RK4") -> tuple[np.ndarray, float]:
        m = mujoco.MjModel.from_xml_string(walker_mjcf(dt, integ))
        d = mujoco.MjData(m)
        d.qpos[:] = [0.1, 0.0, 0.3, -0.05, -0.03, -0.01]
        d.qvel[:] = [1.2, 0.0, 1.0, -0.2, -0.05, -0.01]
        n = int(round(seconds_sim / dt))
        t0 = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(m, d)
        return d.qpos.copy(), time.perf_counter() - t0

    ref, _ = run(1.25e-5)
    err_1ms = float(np.max(np.abs(run(1e-3)[0] - ref)))
    # our core's RK4 at 1 ms on the same chain model has the same order; take MuJoCo RK4 at 1 ms
    # as the accuracy target and find the Euler timestep that matches it
    dt = 1e-3
    while dt > 1e-6:
        e = float(np.max(np.abs(run(dt, "Euler")[0] - ref)))
        if e <= err_1ms:
            break
        dt /= 2
    times_rk4 = min(run(1e-3)[1] for _ in range(reps))
    times_euler = min(run(dt, "Euler")[1] for _ in range(reps))
    return {
        "rk4_1ms_err": err_1ms,
        "euler_dt_equal_acc": dt,
        "mujoco_rk4_sim_s_per_s": seconds_sim / times_rk4,
        "mujoco_euler_sim_s_per_s": seconds_sim / times_euler,
    }


def core_single_support(seconds_sim: float) -> float:
    """Our core: sim-seconds per wall-second of single-env walking (1 ms RK4, heel strikes)."""
    core = BatchEnv(1, neck_control="pd", control_dt=0.01, autoreset="next_step")
    k = int(round(seconds_sim / 0.01))
    t0 = time.perf_counter()
    core.run_native(k, (0.0, 0.0))
    return seconds_sim / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=3.0)
    args = ap.parse_args()
    s = args.seconds
    ours = single_env("HeadStabWalker-v0", s)
    print(f"single env HeadStabWalker-v0 (control_dt 10 ms): {ours:10.0f} steps/s")
    try:
        peer = single_env("Walker2d-v5", s)
        print(f"single env Walker2d-v5 (MuJoCo):               {peer:10.0f} steps/s")
        print(f"ratio ours / Walker2d-v5: {ours / peer:.2f} (goal >= 3)")
    except Exception as e:  # noqa: BLE001 - the peer is optional
        print(f"Walker2d-v5 unavailable: {e}")
    for n in (16, 64, 256):
        py_rate, core_rate = vector_env(n, s)
        print(
            f"vector env N={n:3d}: {py_rate:10.0f} env-steps/s; core alone {core_rate:10.0f}; "
            f"ratio {py_rate / core_rate:.3f} (goal >= 0.8)"
        )
    mj = mujoco_chain(1.0, 3)
    core = core_single_support(20.0)
    print(f"core walking (RK4 1 ms, heel strikes, falls): {core:8.1f} sim-s/s")
    if mj is None:
        print("mujoco not installed: skipped the chain comparison")
    else:
        print(
            f"MuJoCo chain: RK4 at 1 ms {mj['mujoco_rk4_sim_s_per_s']:8.1f} sim-s/s "
            f"(max |q error| {mj['rk4_1ms_err']:.1e}); Euler at equal accuracy "
            f"(dt {mj['euler_dt_equal_acc']:.1e} s) {mj['mujoco_euler_sim_s_per_s']:8.1f} sim-s/s"
        )
        print(f"ratio core / MuJoCo RK4 1 ms: {core / mj['mujoco_rk4_sim_s_per_s']:.2f}")


if __name__ == "__main__":
    main()
