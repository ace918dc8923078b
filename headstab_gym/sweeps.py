"""Resumable random-gain sweeps (MODEL.md section 11) on the local cores or on a Ray cluster.

A sweep is ``n`` samples of :func:`headstab_gym._core.sweep_evaluate`; sample ``i`` is a pure
function of ``(seed, i)``, so the samples can be computed in any order, in chunks of any size,
on any machine, and the table is the same bit for bit. Results go to ``DIR/part-*.parquet``,
one file per finished chunk, keyed by the sample index, written atomically (a temporary file
renamed into place); ``DIR/manifest.json`` records what the sweep computes. Restarted with the
same arguments, a sweep reads the finished chunks and computes only the missing samples: a kill
at any moment loses at most the chunks in flight (a few seconds of work each) and recomputes
nothing that was written. Ctrl-C finishes the chunk in flight, writes it and stops.

Backends: ``"local"`` (default; the Rust batch on all local cores with rayon, no server) and
``"ray"`` (each chunk a Ray task on one CPU; ``address`` joins an existing cluster, otherwise a
local Ray instance is started). Ray is an optional extra: ``pip install 'headstab-gym[ray]'``;
the cluster's workers need ``headstab-gym`` installed too.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from headstab_gym import _core
from headstab_gym._core import WalkerParams

BACKENDS = ("local", "ray")
#: Version of the on-disk format and of the sample semantics; a mismatch refuses to resume.
FORMAT = "headstab-sweep-v1"


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep computes.

    :param n: number of samples (indices ``0 .. n - 1``).
    :param seed: sweep seed.
    :param viability_steps: flat-ground steps of the viability test (paper: 100).
    :param robustness: also run the rough-terrain robustness test on viable samples.
    :param sigma: texture of the robustness test (rad; paper: 0.03).
    :param max_steps: cap of one robustness episode (censored beyond).
    :param episodes: robustness episodes per viable sample and model.
    :param params: base parameters as JSON (``WalkerParams.to_json``); None for the defaults.
    """

    n: int
    seed: int = 0
    viability_steps: int = 100
    robustness: bool = False
    sigma: float = 0.03
    max_steps: int = 100_000
    episodes: int = 1
    params: str | None = None

    def options(self) -> dict[str, Any]:
        """The options of :func:`headstab_gym._core.sweep_evaluate`."""
        return {
            "seed": self.seed,
            "viability_steps": self.viability_steps,
            "robustness": self.robustness,
            "sigma": self.sigma,
            "max_steps": self.max_steps,
            "episodes": self.episodes,
        }

    def walker_params(self) -> WalkerParams | None:
        return None if self.params is None else WalkerParams.from_json(self.params)

    def manifest(self) -> dict[str, Any]:
        d = asdict(self)
        d["format"] = FORMAT
        d["core_version"] = _core.__version__
        return d


@dataclass
class SweepStats:
    """What a run did: samples found on disk, computed now, wall time, backend and workers."""

    found: int = 0
    computed: int = 0
    wall_s: float = 0.0
    backend: str = "local"
    workers: int = 1
    chunks: int = 0
    chunk_times: list[float] = field(default_factory=list)

    @property
    def samples_per_s(self) -> float:
        return self.computed / self.wall_s if self.wall_s > 0 else float("nan")


def evaluate_chunk(spec: SweepSpec, first: int, count: int) -> dict[str, np.ndarray]:
    """Samples ``first .. first + count`` of ``spec`` (the unit of work of every backend)."""
    return _core.sweep_evaluate(first, count, spec.options(), spec.walker_params())


def _part_name(first: int, count: int) -> str:
    return f"part-{first:010d}-{count:07d}.parquet"


def _read_parts(path: Path) -> list[Any]:
    import pyarrow.parquet as pq

    return [pq.read_table(p) for p in sorted(path.glob("part-*.parquet"))]


def _finish_chunk(
    path: Path,
    first: int,
    count: int,
    cols: dict[str, Any],
    started: float,
    stats: SweepStats,
    bar: Any,
) -> None:
    """Write a finished chunk's part file and account for it (time, counts, progress bar)."""
    _write_part(path, first, count, cols)
    stats.chunk_times.append(time.perf_counter() - started)
    stats.computed += count
    stats.chunks += 1
    if bar is not None:
        bar.update(count)


def _write_part(path: Path, first: int, count: int, cols: dict[str, np.ndarray]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table({k: np.asarray(v) for k, v in cols.items()})
    final = path / _part_name(first, count)
    tmp = path / f".{final.name}.{os.getpid()}.tmp"
    pq.write_table(table, tmp)
    os.replace(tmp, final)


def _missing_chunks(done: np.ndarray, n: int, chunk: int) -> list[tuple[int, int]]:
    """Maximal runs of missing indices, cut into chunks of at most ``chunk``."""
    todo = np.ones(n, dtype=bool)
    todo[done[done < n]] = False
    out: list[tuple[int, int]] = []
    i = 0
    while i < n:
        if not todo[i]:
            i += 1
            continue
        j = i
        while j < n and todo[j] and j - i < chunk:
            j += 1
        out.append((i, j - i))
        i = j
    return out


@contextmanager
def _deferred_interrupt() -> Iterator[threading.Event]:
    """Turn Ctrl-C into a flag checked between chunks (so a finished chunk is always written)."""
    stop = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    previous = signal.getsignal(signal.SIGINT)

    def handler(signum: int, frame: Any) -> None:
        if stop.is_set():  # a second Ctrl-C: stop now
            signal.signal(signal.SIGINT, previous)
            raise KeyboardInterrupt
        stop.set()

    signal.signal(signal.SIGINT, handler)
    try:
        yield stop
    finally:
        signal.signal(signal.SIGINT, previous)


def _progress(total: int, initial: int, desc: str, enabled: bool) -> Any:
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, desc=desc, unit="sample", smoothing=0.05)


def _prepare(path: Path, spec: SweepSpec, resume: bool) -> np.ndarray:
    """Create or check the sweep directory; the indices already on disk."""
    path.mkdir(parents=True, exist_ok=True)
    manifest = path / "manifest.json"
    want = spec.manifest()
    if manifest.exists():
        have = json.loads(manifest.read_text())
        parts = list(path.glob("part-*.parquet"))
        if parts and not resume:
            raise ValueError(
                f"{path} already holds {len(parts)} finished chunks; pass resume=True "
                "(--resume) to continue that sweep, or choose another directory"
            )
        diff = [k for k in want if k != "core_version" and have.get(k) != want[k]]
        if parts and diff:
            raise ValueError(
                f"{path} holds a different sweep (differs in {', '.join(diff)}); "
                "choose another directory"
            )
    manifest.write_text(json.dumps(want, indent=2))
    for stale in path.glob(".part-*.tmp"):
        stale.unlink()
    tables = _read_parts(path)
    if not tables:
        return np.zeros(0, dtype=np.uint64)
    return np.concatenate([t.column("index").to_numpy() for t in tables])


def load(path: str | Path) -> Any:
    """The finished samples of the sweep in ``path`` as one pyarrow Table sorted by index
    (duplicates, which a crash between a write and its rename could leave, dropped)."""
    import pyarrow as pa
    import pyarrow.compute as pc

    tables = _read_parts(Path(path))
    if not tables:
        raise ValueError(f"no finished samples in {path}")
    t = pa.concat_tables(tables)
    t = t.take(pc.sort_indices(t, sort_keys=[("index", "ascending")]))
    idx = t.column("index").to_numpy()
    keep = np.r_[True, idx[1:] != idx[:-1]]
    return t.filter(pa.array(keep))


def identical(a: Any, b: Any) -> bool:
    """Whether two sweep tables are equal bit for bit (same columns, types and values; NaN
    compared by its bits, unlike ``Table.equals``)."""
    if a.schema.names != b.schema.names or a.num_rows != b.num_rows:
        return False
    for name in a.schema.names:
        x = np.ascontiguousarray(a.column(name).to_numpy())
        y = np.ascontiguousarray(b.column(name).to_numpy())
        if x.dtype != y.dtype or x.tobytes() != y.tobytes():
            return False
    return True


def run(
    path: str | Path,
    spec: SweepSpec,
    *,
    backend: str = "local",
    address: str | None = None,
    workers: int | None = None,
    chunk: int | None = None,
    resume: bool = False,
    progress: bool = True,
    desc: str = "sweep",
) -> tuple[Any, SweepStats]:
    """Run (or resume) the sweep ``spec`` into ``path``; returns its table and the run's stats.

    :param backend: ``"local"`` or ``"ray"``.
    :param address: Ray cluster address (``"auto"``, ``"ray://host:10001"``, ...); None starts a
        local Ray instance with ``workers`` CPUs.
    :param workers: Ray: CPUs of a local instance (default: all). Local: ignored (rayon uses
        ``RAYON_NUM_THREADS`` or all cores).
    :param chunk: samples per chunk (default: 64 for Ray, 16 per local thread).
    :param resume: continue a sweep already in ``path`` (else a non-empty ``path`` is an error).
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if spec.n < 1:
        raise ValueError(f"a sweep needs n >= 1 samples, got {spec.n}")
    path = Path(path)
    done = _prepare(path, spec, resume)
    stats = SweepStats(found=int(np.unique(done[done < spec.n]).size), backend=backend)
    t0 = time.perf_counter()
    if backend == "local":
        threads = int(os.environ.get("RAYON_NUM_THREADS", "0")) or (os.cpu_count() or 1)
        stats.workers = threads
        todo = _missing_chunks(done, spec.n, chunk or max(16, 16 * threads))
        _run_local(path, spec, todo, stats, progress, desc)
    else:
        todo = _missing_chunks(done, spec.n, chunk or 64)
        _run_ray(path, spec, todo, stats, progress, desc, address, workers)
    stats.wall_s = time.perf_counter() - t0
    return load(path), stats


def _run_local(
    path: Path,
    spec: SweepSpec,
    todo: list[tuple[int, int]],
    stats: SweepStats,
    progress: bool,
    desc: str,
) -> None:
    bar = _progress(spec.n, stats.found, desc, progress)
    try:
        with _deferred_interrupt() as stop:
            for first, count in todo:
                t = time.perf_counter()
                cols = evaluate_chunk(spec, first, count)
                _finish_chunk(path, first, count, cols, t, stats, bar)
                if stop.is_set():
                    raise KeyboardInterrupt
    finally:
        if bar is not None:
            bar.close()


_RAY_TASK: Any = None


def _ray_task() -> Any:
    global _RAY_TASK
    if _RAY_TASK is None:
        import ray

        @ray.remote(num_cpus=1)
        def evaluate_remote(spec_json: str, first: int, count: int) -> dict[str, np.ndarray]:
            os.environ.setdefault("RAYON_NUM_THREADS", "1")
            return evaluate_chunk(SweepSpec(**json.loads(spec_json)), first, count)

        _RAY_TASK = evaluate_remote
    return _RAY_TASK


def ray_available() -> bool:
    """Whether the optional ``ray`` package is installed."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def _run_ray(
    path: Path,
    spec: SweepSpec,
    todo: list[tuple[int, int]],
    stats: SweepStats,
    progress: bool,
    desc: str,
    address: str | None,
    workers: int | None,
) -> None:
    try:
        import ray
    except ImportError as e:
        raise ValueError(
            "the ray backend needs the optional extra: pip install 'headstab-gym[ray]'"
        ) from e
    started = False
    if not ray.is_initialized():
        # one rayon thread per task: Ray spreads the chunks over its CPUs
        env = {"env_vars": {"RAYON_NUM_THREADS": "1"}}
        if address is None:
            ray.init(
                num_cpus=workers or os.cpu_count(),
                include_dashboard=False,
                log_to_driver=False,
                runtime_env=env,
            )
        else:
            ray.init(address=address, log_to_driver=False, runtime_env=env)
        started = True
    try:
        stats.workers = int(ray.cluster_resources().get("CPU", 1))
        task = _ray_task()
        spec_json = json.dumps(asdict(spec))
        in_flight: dict[Any, tuple[int, int, float]] = {}
        queue = list(todo)
        limit = 2 * stats.workers
        bar = _progress(spec.n, stats.found, f"{desc} (ray)", progress)
        try:
            with _deferred_interrupt() as stop:
                while queue or in_flight:
                    while queue and len(in_flight) < limit and not stop.is_set():
                        first, count = queue.pop(0)
                        ref = task.remote(spec_json, first, count)
                        in_flight[ref] = (first, count, time.perf_counter())
                    if not in_flight:
                        break
                    ready, _ = ray.wait(list(in_flight), num_returns=1, timeout=1.0)
                    for ref in ready:
                        first, count, t = in_flight.pop(ref)
                        _finish_chunk(path, first, count, ray.get(ref), t, stats, bar)
                if stop.is_set():
                    raise KeyboardInterrupt
        finally:
            if bar is not None:
                bar.close()
    finally:
        if started:
            ray.shutdown()


__all__ = [
    "BACKENDS",
    "SweepSpec",
    "SweepStats",
    "evaluate_chunk",
    "identical",
    "load",
    "ray_available",
    "run",
]
