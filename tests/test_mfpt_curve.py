"""``headstab mfpt-curve``: the resume key, policy-file rows, interrupted runs, --quiet."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from headstab_gym import cli_mfpt
from headstab_gym.cli import main
from headstab_gym.export import export_neck_law
from headstab_gym.mfpt import mfpt as real_mfpt

# Model A at these textures falls within a few steps: every point costs milliseconds
SIGMAS = "0.04,0.05"


def _args(out: Path, *extra: str, models: str = "A", sigmas: str = SIGMAS) -> list[str]:
    return [
        "mfpt-curve",
        "--sigmas",
        sigmas,
        "--models",
        models,
        "--method",
        "direct",
        "--rel-ci",
        "0.5",
        "--out",
        str(out),
        "--quiet",
        *extra,
    ]


def _csv(out: Path) -> list[dict[str, str]]:
    with open(out / "mfpt_curve.csv", newline="") as f:
        return list(csv.DictReader(f))


def _json(out: Path) -> list[dict]:
    return json.loads((out / "mfpt_curve.json").read_text())


class _Counter:
    """``mfpt`` as the curve calls it, counting calls; raises KeyboardInterrupt on call
    ``interrupt_at`` (1-based) as Ctrl-C would."""

    def __init__(self, interrupt_at: int | None = None) -> None:
        self.calls: list[tuple[str, float]] = []
        self.interrupt_at = interrupt_at

    def __call__(self, target, sigma, *a, **kw):
        self.calls.append((str(target), float(sigma)))
        if self.interrupt_at is not None and len(self.calls) == self.interrupt_at:
            raise KeyboardInterrupt
        return real_mfpt(target, sigma, *a, **kw)


def test_another_seed_or_rel_ci_recomputes_and_reports_only_its_own_points(
    tmp_path, monkeypatch
) -> None:
    out = tmp_path / "c"
    assert main(_args(out, "--seed", "0")) == 0
    first = _csv(out)
    count = _Counter()
    monkeypatch.setattr(cli_mfpt, "mfpt", count)
    assert main(_args(out, "--seed", "1")) == 0
    assert len(count.calls) == 2  # both points recomputed for the new seed
    rows = _json(out)
    assert sorted(r["key"]["seed"] for r in rows) == [0, 0, 1, 1]  # the old points are kept
    second = _csv(out)
    assert len(second) == 2  # but only the current settings' points are reported
    seed1 = {r["sigma"]: r["estimate"] for r in rows if r["key"]["seed"] == 1}
    assert [float(r["mfpt"]) for r in second] == [seed1[0.04], seed1[0.05]]
    assert [r["mfpt"] for r in first] != [r["mfpt"] for r in second]  # other terrain
    # another requested precision is another point too
    assert main(_args(out, "--seed", "1", "--rel-ci", "0.4")) == 0
    assert len(count.calls) == 4
    # and the first settings again find their points
    assert main(_args(out, "--seed", "0")) == 0
    assert len(count.calls) == 4
    assert _csv(out) == first  # the same stored rows


def test_a_policy_file_row_is_reported_under_its_file_name(tmp_path, monkeypatch) -> None:
    law = {"neck": [0.0, 50.0, 0.0, 0.0, 0.6, 0.0], "head": [0.0] * 6, "bias": [0.0, 0.0]}
    pol = tmp_path / "my_law.json"
    export_neck_law(law, pol)
    out = tmp_path / "c"
    assert main(_args(out, models=f"A,{pol}", sigmas="0.05")) == 0
    rows = _csv(out)
    assert [r["target"] for r in rows] == ["A", "my_law.json"]
    assert all(float(r["mfpt"]) >= 0 and int(r["episodes"]) > 0 for r in rows)
    stored = [r for r in _json(out) if r["label"] == "my_law.json"]
    assert len(stored) == 1 and stored[0]["key"]["target"] == str(pol)
    assert len(stored[0]["key"]["sha256"]) == 64
    assert (out / "mfpt_curve.png").stat().st_size > 1000
    # the same file again: nothing recomputed
    count = _Counter()
    monkeypatch.setattr(cli_mfpt, "mfpt", count)
    assert main(_args(out, models=f"A,{pol}", sigmas="0.05")) == 0
    assert count.calls == []
    # other contents at the same path: the policy's point is recomputed, Model A's is not
    export_neck_law({**law, "neck": [0.0, 60.0, 0.0, 0.0, 0.6, 0.0]}, pol)
    assert main(_args(out, models=f"A,{pol}", sigmas="0.05")) == 0
    assert count.calls == [(str(pol), 0.05)]
    assert len(_csv(out)) == 2 and len(_json(out)) == 3


def test_an_interrupted_run_resumes_without_recomputing(tmp_path, monkeypatch) -> None:
    out = tmp_path / "c"
    args = _args(out, sigmas="0.03,0.04,0.05")
    cut = _Counter(interrupt_at=3)
    monkeypatch.setattr(cli_mfpt, "mfpt", cut)
    assert main(args) == 130  # Ctrl-C during the third point
    assert [r["sigma"] for r in _json(out)] == [0.03, 0.04]  # checkpointed as they finished
    assert not (out / "mfpt_curve.json.tmp").exists()
    rest = _Counter()
    monkeypatch.setattr(cli_mfpt, "mfpt", rest)
    assert main(args) == 0
    assert rest.calls == [("A", 0.05)]
    assert [float(r["sigma"]) for r in _csv(out)] == [0.03, 0.04, 0.05]


def test_rows_of_an_older_format_are_kept_but_not_reported(tmp_path) -> None:
    out = tmp_path / "c"
    out.mkdir()
    old = real_mfpt("A", 0.04, "direct", rel_ci=0.5).to_dict()
    old["method_requested"] = "direct"  # the old checkpoint: no key
    (out / "mfpt_curve.json").write_text(json.dumps([old]))
    assert main(_args(out, sigmas="0.04")) == 0
    rows = _json(out)
    assert len(rows) == 2 and "key" not in rows[0] and rows[1]["key"]["sigma"] == 0.04
    assert len(_csv(out)) == 1


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--models", "A,nowhere.json"], "nowhere.json"),
        (["--models", " , "], "--models"),
        (["--method", "auto", "--sigmas", "0,0.05"], "sigma > 0"),
    ],
)
def test_bad_targets_are_refused_before_any_work(tmp_path, capsys, extra, message) -> None:
    out = tmp_path / "c"
    assert main([*_args(out), *extra]) == 2
    assert message in capsys.readouterr().err
    assert not (out / "mfpt_curve.json").exists()


@pytest.mark.parametrize("bad", [["--rel-ci", "1.5"], ["--seed", "-1"], ["--sigmas", "0.1,9"]])
def test_bad_settings_are_usage_errors(tmp_path, bad) -> None:
    with pytest.raises(SystemExit) as e:
        main([*_args(tmp_path / "c"), *bad])
    assert e.value.code == 2


def test_default_out_is_created_with_its_parents(tmp_path, monkeypatch) -> None:
    from headstab_gym.cli import build_parser

    monkeypatch.chdir(tmp_path)  # no results/ here
    args = build_parser().parse_args(["mfpt-curve", "--models", "A", "--sigmas", "0.05"])
    assert args.out == "results/mfpt_curve" and args.sigmas == [0.05]
    args.method, args.rel_ci, args.quiet = "direct", 0.5, True
    assert cli_mfpt.run_curve(args) == 0
    assert (tmp_path / "results" / "mfpt_curve" / "mfpt_curve.csv").exists()
    (tmp_path / "file").write_text("")
    with pytest.raises(SystemExit) as e:
        main(["mfpt-curve", "--out", str(tmp_path / "file")])
    assert e.value.code == 2


def test_a_point_given_twice_is_computed_once(tmp_path, monkeypatch) -> None:
    count = _Counter()
    monkeypatch.setattr(cli_mfpt, "mfpt", count)
    out = tmp_path / "c"
    assert main(_args(out, models="A,A", sigmas="0.05,0.05")) == 0
    assert count.calls == [("A", 0.05)]
    assert len(_json(out)) == 1 and len(_csv(out)) == 1


def test_a_proposal_reaches_the_estimator_and_is_part_of_the_key(tmp_path) -> None:
    """``--proposal`` is passed to importance sampling (its note names the state tilt) and is
    part of the resume key; the direct method, which samples no proposal, gets none and keeps
    the key older checkpoints hold."""
    out = tmp_path / "c"
    args = _args(out, "--proposal", "state_tilt", sigmas="0.05")
    args[args.index("direct")] = "rare"
    assert main(args) == 0
    (row,) = _json(out)
    assert row["key"]["proposal"] == "state_tilt"
    assert any("state tilt" in n for n in row["notes"])
    assert main(_args(out, "--proposal", "state_tilt", sigmas="0.05")) == 0
    direct = [r for r in _json(out) if r["key"]["method"] == "direct"]
    assert len(direct) == 1 and "proposal" not in direct[0]["key"]
    with pytest.raises(SystemExit):
        main(_args(out, "--proposal", "gaussian"))


def _parsed(*argv: str):
    import argparse

    p = argparse.ArgumentParser()
    cli_mfpt.add_parsers(p.add_subparsers())
    return p.parse_args(["mfpt-curve", "--models", "B", *argv])


@pytest.mark.parametrize(
    ("argv", "sigma", "key_top", "passed"),
    [
        # the walker's default ladder below its top is named in the key; mfpt() applies it
        ((), 0.011, 0.0125, {}),
        # at and above the top there is none: the key older checkpoints hold
        ((), 0.0125, None, {}),
        (("--no-ladder",), 0.011, None, {"ladder_top": None}),
        (("--ladder-top", "0.02"), 0.011, 0.02, {"ladder_top": 0.02}),
        # a proposal a ladder cannot carry gets no default ladder
        (("--proposal", "mixture"), 0.011, None, {"proposal": "mixture"}),
        # the direct method samples no proposal: no ladder either
        (("--method", "direct", "--ladder-top", "0.02"), 0.011, None, {}),
        # the renewal estimator fits no proposal: its key names no ladder
        (("--method", "renewal"), 0.011, None, {}),
    ],
)
def test_the_sigma_ladder_in_effect_is_part_of_the_key(argv, sigma, key_top, passed) -> None:
    args = _parsed(*argv)
    key = cli_mfpt.curve_key(cli_mfpt._curve_target("B"), sigma, args)
    assert key.get("ladder_top") == key_top
    assert cli_mfpt.is_options(args) == passed


def test_the_path_template_is_passed_and_part_of_the_key_only_where_it_samples() -> None:
    """``--path-template`` reaches ``mfpt()`` and a curve point's key (so a checkpoint of a run
    without it is not reused); the direct method samples no proposal, so it gets neither."""
    for method in ("auto", "rare"):
        args = _parsed("--path-template", "--method", method)
        assert cli_mfpt.is_options(args) == {"path_template": True}
        key = cli_mfpt.curve_key(cli_mfpt._curve_target("B"), 0.01, args)
        assert key["path_template"] is True
    plain = cli_mfpt.curve_key(cli_mfpt._curve_target("B"), 0.011, _parsed())
    assert "path_template" not in plain
    args = _parsed("--path-template", "--method", "direct")
    assert cli_mfpt.is_options(args) == {}
    assert "path_template" not in cli_mfpt.curve_key(cli_mfpt._curve_target("B"), 0.01, args)


def test_a_kick_point_is_keyed_as_the_kick_and_other_points_keep_their_keys() -> None:
    """Where ``mfpt()``'s default rare-event method is the kick (Model B at sigma <= 0.01), a
    point's key names it and no proposal, so an importance-sampling checkpoint of that point is
    recomputed; Model A there, B above 0.01, B given an importance-sampling option and the
    direct and renewal methods keep the keys they had."""
    b, a = cli_mfpt._curve_target("B"), cli_mfpt._curve_target("A")
    for method in ("auto", "rare"):
        key = cli_mfpt.curve_key(b, 0.01, _parsed("--method", method))
        assert key["rare_method"] == "kick" and "proposal" not in key
    for target, sigma, argv in (
        (a, 0.005, ()),
        (b, 0.0125, ()),
        (b, 0.01, ("--proposal", "mixture")),
        (b, 0.01, ("--method", "direct")),
        (b, 0.01, ("--method", "renewal")),
    ):
        assert "rare_method" not in cli_mfpt.curve_key(target, sigma, _parsed(*argv))


def test_ladder_top_and_no_ladder_exclude_each_other() -> None:
    with pytest.raises(SystemExit):
        _parsed("--ladder-top", "0.02", "--no-ladder")
    with pytest.raises(SystemExit):
        _parsed("--ladder-top", "-0.02")
