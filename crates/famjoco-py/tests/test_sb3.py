"""A Stable-Baselines3 method trained on a famjoco environment learns, and famjoco
evaluates and aggregates it: the Python user's path end to end, at CI size."""

import sys
from pathlib import Path

import pytest

import famjoco

pytest.importorskip("stable_baselines3")
REPO = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(REPO / "examples"))

from sb3_over_a_family import score, train  # noqa: E402


def test_sb3_ppo_balances_the_classic_cartpole_and_famjoco_scores_it():
    # RL Zoo's CartPole-v1 PPO, 40 000 env-steps per seed (about 15 s each here; at
    # 30 000 seed 0 scored 0.994): mean over two seeds at least 0.8 (400 of 500 steps).
    fam = famjoco.family(file=REPO / "tests" / "fixtures" / "cartpole_classic.toml")
    point = fam.point("nominal").id
    scores = [score(train(fam, point, 40_000, seed), fam, point) for seed in (0, 1)]
    assert sum(scores) / 2 >= 0.8, scores
    h = famjoco.aggregate({"sb3-ppo": [[s] for s in scores]}, fam, points=[point], reps=200)
    assert h["methods"][0]["method"] == "sb3-ppo"
    assert h["methods"][0]["overall"] == pytest.approx(sum(scores) / 2)
