"""The robustness scorecard: its plan, its success test, its scores and one tiny real run."""

import json

import pytest

from umsnn_mj.cli import main
from umsnn_mj.errors import ConfigError
from umsnn_mj.studies import robustness as rb


@pytest.mark.parametrize("plant", ["manipulator", "vibro-cart"])
def test_every_family_has_five_levels_and_eight_seeds(plant):
    rows = rb.plan(plant, ["paper"])
    for f in rb.families(plant):
        mine = [r for r in rows if r["family"] == f.name]
        levels = {str(r["level"]) for r in mine if not rb.is_zero(r["level"])}
        assert len(levels) >= 5
        for lv in levels:
            seeds = [r["seed"] for r in mine if str(r["level"]) == lv]
            assert len(seeds) == (8 if f.stochastic else 1)  # deterministic: one rollout per level
    # the perturbation asked for is in the overrides, seeded where it is random
    model = [r for r in rows if r["family"] == "model" and r["level"] == 20]
    assert len({json.dumps(r["overrides"], sort_keys=True) for r in model}) == 8
    assert all(abs(v) <= 20 for r in model for v in r["overrides"].values())


def test_fewer_seeds_are_a_subset_of_more():
    few, many = rb.plan("vibro-cart", ["paper", "pd"], seeds=3), rb.plan("vibro-cart", ["paper", "pd"])
    key = lambda r: json.dumps(r, sort_keys=True)  # noqa: E731
    assert {key(r) for r in few} < {key(r) for r in many}
    assert max(r["seed"] for r in few) == 2
    for bad in (0, -1, 2.5, True):
        with pytest.raises(ConfigError, match="seeds"):
            rb.plan("manipulator", ["paper"], seeds=bad)


def test_success_is_the_stated_task():
    ok = {"diverged": False, "rms_q1": 5e-3, "tau_min": -10.0, "tau_max": 59.0}
    assert rb.succeeded("manipulator", ok)
    assert not rb.succeeded("manipulator", {**ok, "rms_q1": 2e-2})
    assert not rb.succeeded("manipulator", {**ok, "tau_max": 61.0})
    assert not rb.succeeded("manipulator", {**ok, "diverged": True})
    cart = {"diverged": False, "rms_theta": 0.01, "cart_displacement": 0.06}
    assert rb.succeeded("vibro-cart", cart, travel0=0.07)
    assert not rb.succeeded("vibro-cart", {**cart, "cart_displacement": 0.045}, travel0=0.07)  # -36 %
    assert not rb.succeeded("vibro-cart", {**cart, "rms_theta": 0.06}, travel0=0.07)


def test_scores_are_fractions_of_the_non_zero_levels():
    rows = [{"law": "paper", "family": "tau_noise", "level": lv, "seed": 0, "overrides": {}} for lv in (0, 0.1, 0.3)]
    res = [
        {"diverged": False, "rms_q1": 1e-3, "tau_min": 0, "tau_max": 1},
        {"diverged": False, "rms_q1": 1e-3, "tau_min": 0, "tau_max": 1},
        {"diverged": True, "rms_q1": None, "tau_min": None, "tau_max": None},
    ]
    card = rb.scorecard("manipulator", ["paper"], rows, res)
    assert card["laws"]["paper"]["families"]["tau_noise"] == 0.5  # level 0 does not count
    assert card["laws"]["paper"]["levels"]["tau_noise"] == {"0": 1.0, "0.1": 1.0, "0.3": 0.0}
    assert card["laws"]["paper"]["overall"] == 0.5


def test_unknown_law_is_one_line():
    with pytest.raises(
        ConfigError, match="unknown law 'lqr'.*or a scorecard name: paper, theorem1, pd, computed-torque"
    ):
        rb.build_spec("manipulator", ["paper", "lqr"], out="x")


@pytest.mark.slow
def test_a_tiny_scorecard_runs_end_to_end(tmp_path, capsys):
    out = tmp_path / "rob"
    assert (
        main(
            [
                "robustness",
                "manipulator",
                "--laws",
                "paper,pd",
                "--quick",
                "--duration",
                "0.3",
                "--out",
                str(out),
                "--no-progress",
                "--workers",
                "2",
            ]
        )
        == 0
    )
    card = json.loads((out / "scorecard.json").read_text())
    assert set(card["laws"]) == {"paper", "pd"} and card["quick"]
    assert card["rollouts"] == 2 * (4 * 2 * 2 + 3 * 2 + 7)  # stochastic x levels x seeds + ...
    assert card["distinct_rollouts"] < card["rollouts"]  # level 0 of every family is one run
    for f in ("model", "delay", "pushes"):
        assert (out / f"fig_{f}.png").is_file()
    assert (out / "scores.png").is_file() and "| law |" in (out / "scorecard.md").read_text()
    # resumable: a rerun reuses every finished rollout
    assert (
        main(
            [
                "robustness",
                "manipulator",
                "--laws",
                "paper,pd",
                "--quick",
                "--duration",
                "0.3",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    assert json.loads((out / "sweep" / "status.json").read_text())["complete"]
