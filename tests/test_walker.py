import numpy as np
import pytest

import headstab_gym as hg


def test_limit_cycle_is_a_stable_fixed_point(walker_b):
    """Not Newton's own residual (what it stops at) but re-integration: one step from the fixed
    point with 8x finer RK4 steps returns within RK4's documented 1 ms error for Model B
    (MODEL.md section 8: ~3e-4)."""
    lc = walker_b.limit_cycle()
    fine = hg.Walker("B", params={"dt": 1.25e-4})
    xi_fine, info_fine = fine.step_map(lc.xi, 0.0)
    assert info_fine["fall_reason"] is None
    residual = np.max(np.abs(xi_fine - lc.xi))
    assert residual < 1e-3, residual
    assert lc.xi.shape == (12,) and lc.floquet.dtype == np.complex128
    assert lc.stable and np.all(lc.floquet_moduli < 1)
    assert 0.4 < lc.step_period < 0.8 and lc.step_length > 0.3 and lc.speed > 0.5
    xi_next, info = walker_b.step_map(lc.xi, 0.0)
    assert np.max(np.abs(xi_next - lc.xi)) < 1e-8
    assert info["fall_reason"] is None
    assert info["period"] == pytest.approx(lc.step_period)


def test_model_a_limit_cycle_ties_the_neck():
    lc = hg.Walker("A").limit_cycle()
    xi = lc.xi
    assert xi[4] == xi[6] == xi[8]
    assert lc.floquet_moduli.shape == (7,)


def test_accelerations_batched_equal_single(walker_b):
    lc = walker_b.limit_cycle()
    sim = walker_b.simulate(2, record=True, stride=50)
    q, qd = sim["trajectory"]["q"], sim["trajectory"]["qd"]
    batch = walker_b.accelerations(q, qd)
    assert batch.shape == q.shape
    for k in range(0, len(q), 7):
        np.testing.assert_array_equal(batch[k], walker_b.accelerations(q[k], qd[k]))
    # explicit PD torques equal the default PD
    p = walker_b.params
    tau = np.c_[-p.k_n_p * q[:, 4] - p.k_n_d * qd[:, 4], -p.k_h_p * q[:, 5] - p.k_h_d * qd[:, 5]]
    np.testing.assert_allclose(walker_b.accelerations(q, qd, tau), batch, rtol=1e-12, atol=1e-9)
    # a neck torque changes the neck acceleration of model B, not of model A
    a0 = walker_b.accelerations(q[0], qd[0], [0.0, 0.0])
    a1 = walker_b.accelerations(q[0], qd[0], [5.0, 0.0])
    assert abs(a1[4] - a0[4]) > 1.0
    wa = hg.Walker("A")
    np.testing.assert_array_equal(
        wa.accelerations(q[0], qd[0], [5.0, 0.0]), wa.accelerations(q[0], qd[0], [0.0, 0.0])
    )
    assert lc.xi.shape == (12,)


def test_simulate_returns_arrays_and_is_deterministic(walker_b):
    a = walker_b.simulate(15, sigma=0.03, seed=3, record=True, stride=10)
    b = walker_b.simulate(15, sigma=0.03, seed=3)
    c = walker_b.simulate(15, sigma=0.03, seed=4)
    n = a["steps"]
    assert a["xi"].shape == (n, 12) and a["period"].shape == (n,)
    np.testing.assert_array_equal(a["xi"], b["xi"])
    assert not np.array_equal(a["next_slope"], c["next_slope"][: len(a["next_slope"])])
    tr = a["trajectory"]
    assert tr["q"].shape[1] == 6 and len(tr["t"]) == len(tr["energy"]) == len(tr["tau_n"])
    assert np.all(np.diff(tr["t"]) > 0)
    assert b["trajectory"] is None


def test_rosenbrock_w_walker_is_near_the_rk4_cycle_and_deterministic():
    """The selectable Rosenbrock-W grid: its fixed point within RK4's own 1 ms error of RK4's
    (MODEL.md section 8: RK4 3.3e-4 from the converged one, Rosenbrock-W 6e-5)."""
    w = hg.Walker("B", params={"integrator": "rosenbrock_w"})
    lc = w.limit_cycle()
    rk4 = hg.Walker("B").limit_cycle()
    assert np.max(np.abs(lc.xi - rk4.xi)) < 5e-4
    a = w.simulate(10, sigma=0.03, seed=3)
    b = w.simulate(10, sigma=0.03, seed=3)
    np.testing.assert_array_equal(a["xi"], b["xi"])


def test_simulate_reports_falls():
    r = hg.Walker("A").simulate(500, sigma=0.06, seed=1)
    assert r["fall_reason"] in hg.FALL_REASONS
    assert r["steps"] < 500


def test_bad_arguments_raise():
    with pytest.raises(ValueError):
        hg.Walker("C")
    w = hg.Walker("B")
    with pytest.raises(ValueError):
        w.accelerations(np.zeros(5), np.zeros(5))
    with pytest.raises(hg.InvalidArgumentError):
        w.accelerations(np.full(6, np.nan), np.zeros(6))
    with pytest.raises(ValueError):
        w.step_map(np.zeros(11))
    with pytest.raises(ValueError):
        w.simulate(3, sigma=-1.0)
    with pytest.raises(hg.InvalidParameterError):
        hg.Walker("B", params={"m_h": -1.0})


def test_rust_panic_becomes_headstab_error():
    with pytest.raises(hg.HeadstabError, match="panic"):
        hg._core._panic_for_tests()


def test_gil_released_during_simulate():
    """Python code keeps running in another thread while Rust simulates. The main thread sleeps
    briefly (the worker is then inside a ~0.5-1 s Rust call) and counts while the worker is alive:
    with the GIL held for the whole call, the sleep would only return after the call, leaving
    nothing to count."""
    import threading
    import time

    w = hg.Walker("B")
    w.limit_cycle()
    started = threading.Event()

    def work():
        started.set()
        w.simulate(3000, sigma=0.0)

    t = threading.Thread(target=work)
    t.start()
    started.wait()
    time.sleep(0.02)
    count = 0
    while t.is_alive():
        count += 1
    t.join()
    assert count > 100, f"main thread advanced only {count} times while Rust simulated"
