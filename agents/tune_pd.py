"""Search the tuned-PD baseline: the best linear neck law by MFPT, with Optuna.

    python agents/tune_pd.py --stage gains  --trials 150 --out runs/tune_pd
    python agents/tune_pd.py --stage linear --trials 400 --out runs/tune_pd

A neck law is ``tau = bias - K x`` on ``x = (alpha, gamma, beta, alpha', gamma', beta')`` (the
torso, neck and head angles and rates), evaluated at the physics rate like the paper's PD
(``headstab_gym.policies.TunedPD``). Stage ``gains`` searches the four PD gains of the paper's
law (log-uniform, from a tenth of the paper's to the limits below); stage ``linear`` starts from
the best ``gains`` law and adds the cross terms on the torso and the other joint, and the biases.

Objective: the direct MFPT at ``--sigma`` (default 0.03) over ``--episodes`` episodes on the tuning
streams (:data:`headstab_gym.streams.TUNING_SEED`); the best law is then scored on the held-out
leaderboard streams (:data:`headstab_gym.streams.LEADERBOARD_SEED`) at sigma 0.02 and 0.03, and at
half the physics step (an integration check: a law whose score depends on the integrator's error
would be an artefact). Damping gains are capped at 1.5x the paper's: beyond, the neck-head mode
leaves RK4's stability region at 1 ms. The study is stored in SQLite, so a killed search resumes.
Outputs in ``--out``: ``trials_<stage>.csv``, ``best_<stage>.json`` and ``tuned_pd.json`` (a
native policy file of the law).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
from typing import Any

from headstab_gym._core import WalkerParams
from headstab_gym.export import export_neck_law
from headstab_gym.mfpt import mfpt
from headstab_gym.streams import LEADERBOARD_SEED, TUNING_SEED

P = WalkerParams()
#: The paper's law (MODEL.md section 3) as a neck law.
PAPER = {
    "neck": [0.0, P.k_n_p, 0.0, 0.0, P.k_n_d, 0.0],
    "head": [0.0, 0.0, P.k_h_p, 0.0, 0.0, P.k_h_d],
    "bias": [0.0, 0.0],
}
#: Search box of the diagonal gains: (low, high) with the paper's value inside.
GAIN_BOX = {
    "k_n_p": (0.1 * P.k_n_p, 5.0 * P.k_n_p),
    "k_n_d": (0.1 * P.k_n_d, 1.5 * P.k_n_d),
    "k_h_p": (0.1 * P.k_h_p, 5.0 * P.k_h_p),
    "k_h_d": (0.1 * P.k_h_d, 1.5 * P.k_h_d),
}
#: Search box of the cross terms (N m/rad, N m s/rad) and biases (N m).
CROSS_BOX = {
    "n_alpha": (-100.0, 100.0),
    "n_alpha_dot": (-20.0, 20.0),
    "n_beta": (-100.0, 100.0),
    "n_beta_dot": (-0.5, 0.5),
    "h_alpha": (-100.0, 100.0),
    "h_alpha_dot": (-20.0, 20.0),
    "h_gamma": (-100.0, 100.0),
    "h_gamma_dot": (-0.5, 0.5),
    "bias_n": (-3.0, 3.0),
    "bias_h": (-3.0, 3.0),
}


def law_of(v: dict[str, float]) -> dict[str, list[float]]:
    """The neck law of a parameter dict (missing entries: the paper's / zero)."""
    g = lambda k, d: float(v.get(k, d))  # noqa: E731
    return {
        "neck": [
            g("n_alpha", 0.0),
            g("k_n_p", P.k_n_p),
            g("n_beta", 0.0),
            g("n_alpha_dot", 0.0),
            g("k_n_d", P.k_n_d),
            g("n_beta_dot", 0.0),
        ],
        "head": [
            g("h_alpha", 0.0),
            g("h_gamma", 0.0),
            g("k_h_p", P.k_h_p),
            g("h_alpha_dot", 0.0),
            g("h_gamma_dot", 0.0),
            g("k_h_d", P.k_h_d),
        ],
        "bias": [g("bias_n", 0.0), g("bias_h", 0.0)],
    }


def score(
    law: dict[str, Any],
    sigma: float,
    episodes: int,
    seed: int,
    params: WalkerParams | None = None,
    max_steps: int = 1_000_000,
) -> Any:
    return mfpt(
        law, sigma, "direct", episodes=episodes, seed=seed, params=params, max_steps=max_steps
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    ap.add_argument("--stage", choices=["gains", "linear"], default="gains")
    ap.add_argument("--trials", type=int, default=150)
    ap.add_argument("--sigma", type=float, default=0.03, help="objective texture (rad)")
    ap.add_argument("--episodes", type=int, default=400, help="episodes per trial")
    ap.add_argument("--heldout-episodes", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0, help="sampler seed")
    ap.add_argument("--out", default="runs/tune_pd")
    args = ap.parse_args(argv)

    import optuna

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    storage = f"sqlite:///{(out / 'study.db').resolve()}"
    start: dict[str, float] = {}
    if args.stage == "linear":
        prev = out / "best_gains.json"
        if not prev.exists():
            raise SystemExit(f"run --stage gains first (no {prev})")
        start = json.loads(prev.read_text())["params"]

    def objective(trial: Any) -> float:
        v = dict(start)
        if args.stage == "gains":
            for k, (lo, hi) in GAIN_BOX.items():
                v[k] = trial.suggest_float(k, lo, hi, log=True)
        else:
            for k, (lo, hi) in CROSS_BOX.items():
                v[k] = trial.suggest_float(k, lo, hi)
        r = score(law_of(v), args.sigma, args.episodes, TUNING_SEED)
        trial.set_user_attr("ci95", list(r.ci95))
        return float(r.estimate)

    sampler = optuna.samplers.TPESampler(seed=args.seed, multivariate=True)
    study = optuna.create_study(
        study_name=f"tuned_pd_{args.stage}_sigma{args.sigma:g}",
        storage=storage,
        direction="maximize",
        sampler=sampler,
        load_if_exists=True,
    )
    if len(study.trials) == 0:
        # the paper's law (and, for the linear stage, the best diagonal law) as the first trial
        study.enqueue_trial(
            {k: P.__getattribute__(k) for k in GAIN_BOX}
            if args.stage == "gains"
            else {k: 0.0 for k in CROSS_BOX}
        )
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    left = max(0, args.trials - len([t for t in study.trials if t.state.is_finished()]))
    study.optimize(objective, n_trials=left, show_progress_bar=True)
    # search time: the trials' own durations (a resumed study counts every trial once)
    wall = sum(
        (t.datetime_complete - t.datetime_start).total_seconds()
        for t in study.trials
        if t.datetime_complete is not None and t.datetime_start is not None
    )

    with open(out / f"trials_{args.stage}.csv", "w", newline="") as f:
        keys = sorted({k for t in study.trials for k in t.params})
        w = csv.writer(f)
        w.writerow(["number", "mfpt", *keys])
        for t in study.trials:
            if t.value is not None:
                w.writerow([t.number, t.value, *[t.params.get(k, "") for k in keys]])
    best = {**start, **study.best_params}
    law = law_of(best)
    held: dict[str, Any] = {}
    for sigma in (0.02, 0.03):
        for name, params in (("dt_1ms", None), ("dt_0.5ms", WalkerParams(dt=5e-4))):
            r = score(law, sigma, args.heldout_episodes, LEADERBOARD_SEED, params)
            held[f"sigma_{sigma:g}_{name}"] = {"mfpt": r.estimate, "ci95": list(r.ci95)}
    for sigma in (0.02, 0.03):
        r = score(PAPER, sigma, args.heldout_episodes, LEADERBOARD_SEED)
        held[f"paper_sigma_{sigma:g}"] = {"mfpt": r.estimate, "ci95": list(r.ci95)}
    doc = {
        "stage": args.stage,
        "objective": {"sigma": args.sigma, "episodes": args.episodes, "seed": TUNING_SEED},
        "trials": len(study.trials),
        "best_objective": study.best_value,
        "params": best,
        "neck_law": law,
        "heldout": held,
        "search_wall_s": wall,
    }
    (out / f"best_{args.stage}.json").write_text(json.dumps(doc, indent=1))
    export_neck_law(law, out / "tuned_pd.json", meta={"found_by": "agents/tune_pd.py", **doc})
    print(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
