"""Random-gain sweep throughput: samples per second per core, local against Ray, in one run.

python benchmarks/sweep_throughput.py [--samples 400] [--rounds 3] [--ray] [--json out.json]

The same viability samples (MODEL.md section 11: 100 flat steps of A and of B from the default
gains' limit cycle) are evaluated, alternating in ``--rounds`` rounds (the machine may be shared:
only same-run ratios mean anything; the median is reported):

1. local backend, 1 rayon thread (samples/s/core);
2. local backend, all cores (``os.cpu_count()`` threads);
3. with ``--ray``: the Ray backend with 2 workers on a local instance (started once, outside the
   timing), chunks of 16 samples; its table is checked bit for bit against the local one.

Then the projected wall time of the paper-sized sweep (2,270,600 samples) on this machine and on
a 64-core Ray cluster (samples/s/core x cores, i.e. assuming linear scaling), and the robustness
sweep's cost per sample (``--robust`` samples at sigma = 0.03, 1 episode, cap 100000).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from headstab_gym import sweeps

FULL = 2_270_600


def _local(spec: sweeps.SweepSpec, threads: int) -> float:
    """Wall time of one chunk of ``spec`` in a fresh process with ``threads`` rayon threads."""
    code = (
        "import time\n"
        "from headstab_gym import sweeps\n"
        f"spec = sweeps.SweepSpec(**{spec.__dict__!r})\n"
        "t = time.perf_counter()\n"
        "sweeps.evaluate_chunk(spec, 0, spec.n)\n"
        "print(time.perf_counter() - t)\n"
    )
    env = dict(os.environ, RAYON_NUM_THREADS=str(threads))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(out.stderr)
    return float(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=400)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--robust", type=int, default=100)
    ap.add_argument("--ray", action="store_true")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    cores = os.cpu_count() or 1
    workers = {"local_1": 1, f"local_{cores}": cores}
    if args.ray:
        import ray

        ray.init(
            num_cpus=2,
            include_dashboard=False,
            log_to_driver=False,
            runtime_env={"env_vars": {"RAYON_NUM_THREADS": "1"}},
        )
        workers["ray_2"] = 2
    times: dict[str, list[float]] = {k: [] for k in workers}
    identical = None
    for r in range(args.rounds):
        # new samples each round (seed r), the same ones for every contender
        spec = sweeps.SweepSpec(n=args.samples, seed=r)
        times["local_1"].append(_local(spec, 1))
        times[f"local_{cores}"].append(_local(spec, cores))
        if args.ray:
            with tempfile.TemporaryDirectory() as d:
                t = time.perf_counter()
                table, _ = sweeps.run(
                    Path(d) / "ray", spec, backend="ray", chunk=16, progress=False
                )
                times["ray_2"].append(time.perf_counter() - t)
                if r == 0:
                    local, _ = sweeps.run(Path(d) / "local", spec, progress=False)
                    identical = sweeps.identical(local, table)
                    print(f"ray table identical to local: {identical}")
    res: dict[str, Any] = {"samples": args.samples, "rounds": args.rounds, "cores": cores}
    res["ray_identical_to_local"] = identical
    res["loadavg"] = os.getloadavg()
    for k, v in times.items():
        med = statistics.median(v)
        res[k] = {
            "median_s": med,
            "samples_per_s": args.samples / med,
            "samples_per_s_per_core": args.samples / med / workers[k],
        }
        print(
            f"{k:>9}: {args.samples / med:8.2f} samples/s, "
            f"{args.samples / med / workers[k]:7.2f} per core (median of {len(v)})"
        )
    per_core = res["local_1"]["samples_per_s_per_core"]
    res["projected_full_hours_this_machine"] = FULL / (per_core * cores) / 3600
    res["projected_full_hours_64_cores"] = FULL / (per_core * 64) / 3600
    print(
        f"full viability sweep ({FULL} samples): "
        f"{res['projected_full_hours_this_machine']:.1f} h on {cores} cores, "
        f"{res['projected_full_hours_64_cores']:.2f} h on 64 cores"
    )
    if args.robust:
        rspec = sweeps.SweepSpec(n=args.robust, seed=0, robustness=True, max_steps=100_000)
        t = _local(rspec, 1)
        res["robustness_s_per_sample_1_core"] = t / args.robust
        print(f"robustness sweep: {t / args.robust:.3f} s per sample on one core")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
