"""famjoco.select and famjoco.aggregate give what the CLI gives on the same input."""

import json
import warnings

import numpy as np
import pytest

import famjoco


@pytest.mark.parametrize("method", ["m1", "m2", "m3", "m2u"])
def test_select_writes_the_clis_selection_file(cli, tmp_path, method):
    cli_file = tmp_path / "cli.toml"
    cli("select", "cartpole", "--budget", "12", "--method", method, "--seed", "5", "--out", str(cli_file))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sel = famjoco.select("cartpole", budget=12, method=method, seed=5, out=tmp_path / "py.toml")
    # M3 on five varying features warns as `famjoco select` does (K < 2^5).
    assert [str(w.message).startswith("M3 with K = 12 on 5 varying features") for w in caught] == ([True] if method == "m3" else [])
    assert sel.text == cli_file.read_text() == (tmp_path / "py.toml").read_text()
    assert len(sel.ids) == len(sel.weights) and abs(sum(sel.weights) - 1) < 1e-9


def table(rng, methods, seeds, points):
    return {m: rng.uniform(-1500, -100, size=(seeds, points)) for m in methods}


def test_aggregate_equals_the_clis_on_the_same_table(cli, tmp_path):
    fam = famjoco.family("half_cheetah")
    rng = np.random.default_rng(1)
    scores = {m: rng.uniform(0, 4000, size=(3, len(fam))) for m in ("sac", "mine")}
    scores["mine"][1, 7] = np.nan  # one seed not run
    rows = ["point,method,seed,score"]
    for m, a in scores.items():
        for s in range(a.shape[0]):
            rows += [f"{i},{m},{s},{float(a[s, i])!r}" for i in range(a.shape[1]) if not np.isnan(a[s, i])]
    csv = tmp_path / "scores.csv"
    csv.write_text("\n".join(rows) + "\n")
    want = json.loads(cli("aggregate", str(csv), "--family", "half_cheetah", "--format", "json", "--reps", "300"))
    got = famjoco.aggregate(scores, "half_cheetah", reps=300)
    assert got == want
    # Over a selection: its columns only, weighted as the file says.
    sel = famjoco.select("half_cheetah", budget=6, method="m3", seed=2, out=tmp_path / "sel.toml")
    sub = {m: a[:, sel.ids] for m, a in scores.items()}
    rows = ["point,method,seed,score"] + [f"{i},{m},{s},{float(a[s, k])!r}" for m, a in sub.items() for s in range(3) for k, i in enumerate(sel.ids) if not np.isnan(a[s, k])]
    csv.write_text("\n".join(rows) + "\n")
    want = json.loads(cli("aggregate", str(csv), "--family", "half_cheetah", "--selection", str(tmp_path / "sel.toml"), "--format", "json", "--reps", "300"))
    assert famjoco.aggregate(sub, "half_cheetah", points=sel.ids, selection=tmp_path / "sel.toml", reps=300) == want


def test_aggregate_refuses_a_table_of_the_wrong_shape_and_an_incomplete_family():
    with pytest.raises(ValueError, match="scores\\['a'\\] has 4 columns; 5 points were named"):
        famjoco.aggregate({"a": np.zeros((2, 4))}, "pendulum5")
    with pytest.raises(ValueError, match="method `a` has no score for 1 of 5 points \\(ids 3\\)"):
        famjoco.aggregate({"a": np.zeros((2, 4))}, "pendulum5", points=[0, 1, 2, 4])


def test_report_writes_the_clis_report_directory(cli, tmp_path):
    fam = famjoco.family("pendulum5")
    rng = np.random.default_rng(3)
    scores = {m: rng.uniform(20, 200, size=(2, len(fam))) for m in ("ppo", "mine")}
    rows = ["point,method,seed,score"] + [f"{i},{m},{s},{float(a[s, i])!r}" for m, a in scores.items() for s in range(2) for i in range(len(fam))]
    csv = tmp_path / "scores.csv"
    csv.write_text("\n".join(rows) + "\n")
    cli("report", str(csv), "--family", "pendulum5", "--out", str(tmp_path / "cli"), "--reps", "200", "--sensitivity-reps", "5")
    md = famjoco.report(scores, "pendulum5", tmp_path / "py", reps=200, sensitivity_reps=5)
    assert md == str(tmp_path / "py" / "report.md")
    want = sorted(p.name for p in (tmp_path / "cli").iterdir())
    assert sorted(p.name for p in (tmp_path / "py").iterdir()) == want
    assert {"report.md", "headline.json", "contributions.csv", "sensitivity.csv", "profile.svg"} <= set(want)
    for name in want:
        assert (tmp_path / "py" / name).read_bytes() == (tmp_path / "cli" / name).read_bytes(), name
