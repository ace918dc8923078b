"""Native policy throughput: walking steps per second of exported policies against Model B.

    RAYON_NUM_THREADS=1 python benchmarks/policy_speed.py --json policy_speed.json

Every target walks the same direct-MFPT episodes (terrain seed, sigma) in the core, one thread
(set ``RAYON_NUM_THREADS=1`` before the run for per-core numbers). The peers are measured in the
same run, interleaved over ``--repeats`` rounds, and the ratio to Model B's walking steps per second
is reported (the issue's target: exported policies at >= 80 % of Model B). Policies: a random
64x64 tanh MLP exported in each mode (it never learned anything, but it costs what a trained one
costs), and any ``--policies`` files.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from headstab_gym import _core
from headstab_gym.export import NativePolicy


def random_policy(obs_dim: int, action_dim: int, control: dict[str, Any], seed: int = 0) -> str:
    """A 64x64 tanh MLP with small random weights as a policy file."""
    rng = np.random.default_rng(seed)
    sizes = [obs_dim, 64, 64, action_dim]
    layers = []
    for i, o in zip(sizes[:-1], sizes[1:], strict=True):
        layers.append(
            {
                "weight": (rng.standard_normal((o, i)) * 0.3 / np.sqrt(i)).tolist(),
                "bias": np.zeros(o).tolist(),
            }
        )
    mlp = {
        "layers": layers,
        "activation": "tanh",
        "output_activation": "identity",
        "obs_norm": {
            "mean": np.zeros(obs_dim).tolist(),
            "var": np.ones(obs_dim).tolist(),
            "clip": 10.0,
            "epsilon": 1e-8,
        },
    }
    return json.dumps(
        {"format": "headstab-policy-v2", "control": control, "params": None, "mlp": mlp}
    )


def steps_per_second(target: Any, sigma: float, episodes: int, seed: int) -> tuple[float, int]:
    t0 = time.perf_counter()
    steps, _ = _core.direct_episodes(target, sigma, seed, 0, episodes, 100_000)
    dt = time.perf_counter() - t0
    total = int(np.sum(steps))
    return total / dt, total


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sigma", type=float, default=0.02)
    ap.add_argument("--episodes", type=int, default=32)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--policies", default="", help="comma-separated policy files")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    targets: dict[str, Any] = {"B": "B"}
    for mode, extra in (
        ("setpoint", {}),
        ("residual", {}),
        ("torque", {}),
        ("setpoint", {"act_at": "heel_strike", "gain_scales": True, "observe_next_slope": True}),
    ):
        control = json.loads(_core.control_spec_json(neck_control=mode, **extra))
        probe = _core.BatchEnv(1, neck_control=mode, **extra)
        text = random_policy(probe.obs_dim, probe.action_dim, control)
        name = f"mlp64x64_{mode}" + ("_per_step" if extra else "")
        targets[name] = NativePolicy(text)._core
    for p in [p for p in args.policies.split(",") if p]:
        targets[Path(p).stem] = NativePolicy.load(p)._core
    rates: dict[str, list[float]] = {k: [] for k in targets}
    for _ in range(args.repeats):
        for k, t in targets.items():
            r, _ = steps_per_second(t, args.sigma, args.episodes, args.seed)
            rates[k].append(r)
    ref = float(np.median(rates["B"]))
    rows = []
    print(f"{'target':>28} {'walking steps/s':>16} {'vs B':>7}")
    for k, v in rates.items():
        med = float(np.median(v))
        rows.append({"target": k, "steps_per_s": med, "ratio_to_B": med / ref, "runs": v})
        print(f"{k:>28} {med:16.0f} {med / ref:7.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
