"""IPPO and MAPPO from reward: the observation layout, the exported actor, the per-AMR sampler, the recipe's
errors and a short training run that resumes (``warehouse_marl.rl.marl``)."""

from __future__ import annotations

import json

import numpy as np
import pytest

th = pytest.importorskip("torch")
pytest.importorskip("sb3_contrib")

from warehouse_marl.core import Simulation
from warehouse_marl.core.replication import run_policy
from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.envs.aec import WarehouseAecEnv
from warehouse_marl.envs.candidates import CandidateEncoder
from warehouse_marl.policies.distilled import DistilledDispatch
from warehouse_marl.rl.distill import dev_split
from warehouse_marl.rl.marl import input_stats, make_sampler, train_marl
from warehouse_marl.rl.marl_collect import Observer
from warehouse_marl.rl.marl_config import MarlConfig
from warehouse_marl.rl.marl_policy import CandidateExtractor, MaskedScorer, ObservationLayout
from warehouse_marl.rl.scorer import NumpyScorer

TINY = {"decisions": 600, "num_envs": 3, "n_steps": 300, "batch_size": 100, "n_epochs": 2, "eval_every": 300,
        "eval_seeds": 2, "stats_decisions": 100, "hidden": 16}


def _random_policy(rng):
    def policy(obs, masks):
        actions = np.array([rng.choice(np.flatnonzero(m)) for m in masks])
        return actions, rng.normal(size=len(actions)), np.zeros(len(actions))
    return policy


def test_the_layout_packs_candidates_into_their_slots_and_splits_them_back():
    layout = ObservationLayout(slots=5, inputs=3, state_size=2)
    rows, context = np.array([[1.0, 2.0], [3.0, 4.0]], np.float32), np.array([9.0], np.float32)
    obs = layout.pack(np.array([4, 1]), rows, context, np.array([7.0, 8.0]))
    valid, grid, state = layout.split(th.as_tensor(obs[None]))
    assert valid[0].tolist() == [0, 1, 0, 0, 1]
    assert grid[0, 4].tolist() == [1, 2, 9] and grid[0, 1].tolist() == [3, 4, 9]
    assert grid[0, [0, 2, 3]].abs().sum() == 0 and state[0].tolist() == [7, 8]


def test_the_masked_scorer_on_padded_rows_is_the_numpy_scorer_on_the_valid_ones():
    th.manual_seed(0)
    scorer = MaskedScorer(6, 8)
    with th.no_grad():
        scorer.in_mean.uniform_(-1, 1)
        scorer.in_std.uniform_(0.5, 2)
    rows = th.randn(1, 7, 6)
    rows[..., 4:] = th.randn(2)  # the context, the same in every row
    valid = th.tensor([[1, 0, 1, 1, 0, 0, 1]], dtype=th.float32)
    with th.no_grad():
        padded = scorer(rows, valid)[0, valid[0].bool()].numpy()
    keep = rows[0, valid[0].bool()].numpy()
    reference = NumpyScorer(scorer.state_dict()).scores(keep[:, :4], keep[0, 4:])
    np.testing.assert_allclose(padded, reference, rtol=1e-5, atol=1e-5)


def test_the_state_of_a_smaller_fleet_leaves_the_missing_amr_blocks_zero():
    env = WarehouseAecEnv("S1A2", reward="makespan")
    env.reset(seed=3)
    observer = Observer(env, CandidateEncoder(), state_amrs=4)
    state, raw = observer.state(), env.state()
    slices = env.feature_slices()
    amr = slices["amr0"].stop - slices["amr0"].start
    start = slices["amr1"].stop  # the first task block of the 2-AMR state
    assert len(state) == len(raw) + 2 * amr
    np.testing.assert_array_equal(state[:start], raw[:start])
    assert not state[start: start + 2 * amr].any()
    np.testing.assert_array_equal(state[start + 2 * amr:], raw[start:])
    with pytest.raises(ValueError, match="state_amrs"):
        Observer(env, CandidateEncoder(), state_amrs=1)


def test_each_amrs_makespan_rewards_add_up_to_the_replications_makespan():
    config = MarlConfig(algo="mappo", scenarios=("S2A3-v0",), num_envs=2)
    sampler = make_sampler(config, [get_scenario("S2A3")], seed_start=5)
    replications = sampler.collect(_random_policy(np.random.default_rng(0)), 50)
    assert len(replications) >= 3 and sampler.next_seed >= 5 + len(replications)
    for rep in replications:
        assert rep.decisions == 20 and not rep.truncated
        for steps in rep.steps:  # an AMR pays 0.01 a time step from its first request (t = 0) to the end
            assert sum(step[5] for step in steps) == pytest.approx(-0.01 * rep.metrics["makespan"])
            for obs, mask, action, *_ in steps:
                assert mask[action] and obs[action] == 1.0  # the slot chosen holds a candidate
                assert (obs[: len(mask)] == mask).all()


def test_the_sampler_repeats_its_replications_from_the_same_seed():
    config = MarlConfig(scenarios=("S2A4-v0",), num_envs=2)
    runs = []
    for _ in range(2):
        sampler = make_sampler(config, [get_scenario("S2A4")], seed_start=11)
        reps = sampler.collect(_random_policy(np.random.default_rng(1)), 40)
        runs.append([(rep.seed, rep.metrics["makespan"]) for rep in reps])
    assert runs[0] == runs[1]


def test_input_stats_cover_every_input_and_the_state():
    config = MarlConfig(algo="mappo", scenarios=("S2A4-v0",), num_envs=2)
    sampler = make_sampler(config, [get_scenario("S2A4")], seed_start=0)
    stats = input_stats(sampler, 60, seed=0)
    layout = sampler.layout
    assert stats["in_mean"].shape == (layout.inputs,) and (stats["in_std"] > 0).all()
    assert stats["state_mean"].shape == (layout.state_size,) and (stats["state_std"] > 0).all()
    extractor = CandidateExtractor(layout.space(), layout, 8, "state", **stats)
    assert extractor(th.zeros(3, layout.size)).shape == (3, layout.slots + 8)


@pytest.mark.parametrize("data, message", [
    ({"algo": "qmix"}, "algo must be one of"),
    ({"lr": 0.1}, "unknown key 'lr'"),
    ({"decisions": "many"}, 'decisions must be an integer, got "many"'),
    ({"decisions": 1.5}, "decisions must be an integer, got 1.5"),
    ({"learning_rate": True}, "learning_rate must be a number, got true"),
    ({"scenarios": "S2A4-v0"}, "scenarios must be a list"),
    ({"num_envs": 4}, "multiple of the 3 scenarios"),
    ({"gamma": 1.5}, r"gamma must be a number in \(0, 1\]"),
    ({"reward": "speed"}, "reward must be one of"),
])
def test_a_bad_recipe_is_one_line_naming_the_file_and_key(tmp_path, data, message):
    path = tmp_path / "recipe.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=message) as info:
        MarlConfig.load(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_a_recipe_that_is_not_json_or_missing_is_refused(tmp_path):
    path = tmp_path / "recipe.json"
    path.write_text("{algo: ippo")
    with pytest.raises(ValueError, match="not a JSON recipe"):
        MarlConfig.load(path)
    with pytest.raises(FileNotFoundError, match="no such recipe"):
        MarlConfig.load(tmp_path / "nope.json")


def test_lifelong_scenarios_need_the_flow_time_reward_and_one_track(tmp_path):
    with pytest.raises(ValueError, match="use 'flow_time'"):
        train_marl(MarlConfig(scenarios=("S2A4-P85-v0",), num_envs=1), tmp_path / "a")
    with pytest.raises(ValueError, match="mix batch and lifelong"):
        train_marl(MarlConfig(scenarios=("S2A4-v0", "S2A4-P85-v0"), reward="flow_time", num_envs=2), tmp_path / "b")
    with pytest.raises(ValueError, match="seed must be an integer"):
        train_marl(MarlConfig(), tmp_path / "c", seed=-1)


def _points(curve):
    return [{k: v for k, v in row.items() if k != "wall_s"} for row in curve]


def test_an_interrupted_run_resumes_into_the_run_that_was_not_interrupted(tmp_path, monkeypatch):
    from warehouse_marl.rl import marl

    config = MarlConfig(algo="mappo", **TINY)
    whole = train_marl(MarlConfig(**{**config.to_dict(), "decisions": 900}), tmp_path / "whole", seed=1,
                       progress=False)
    assert [row["decisions"] for row in whole["curve"]] == [0, 300, 600, 900]

    out = tmp_path / "run"
    first = train_marl(config, out, seed=1, progress=False)
    assert _points(first["curve"]) == _points(whole["curve"][:3])
    with pytest.raises(ValueError, match="already holds a run"):
        train_marl(config, out, seed=1, progress=False)
    with pytest.raises(ValueError, match="training seed 1, not 2"):
        train_marl(config, out, seed=2, resume=True, progress=False)
    with pytest.raises(ValueError, match="n_steps=300, this one 150"):
        train_marl(MarlConfig(**{**config.to_dict(), "n_steps": 150}), out, seed=1, resume=True, progress=False)

    longer = MarlConfig(**{**config.to_dict(), "decisions": 900})
    real = marl.dev_evaluation
    calls = []

    def killed_at_the_next_evaluation(*args):
        calls.append(1)
        raise KeyboardInterrupt

    monkeypatch.setattr(marl, "dev_evaluation", killed_at_the_next_evaluation)
    with pytest.raises(KeyboardInterrupt):  # 300 more decisions trained, then killed before the checkpoint
        train_marl(longer, out, seed=1, resume=True, progress=False)
    assert calls and json.loads((out / "checkpoint.json").read_text())["decisions"] == 600
    monkeypatch.setattr(marl, "dev_evaluation", real)
    second = train_marl(longer, out, seed=1, resume=True, progress=False)
    assert _points(second["curve"]) == _points(whole["curve"])
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["900.pt", "900.zip"]

    # the shipped actor is the best dev evaluation's, and the numpy dispatcher reproduces that evaluation
    best = second["best"]
    assert best["mean_ratio"] == min(row["mean_ratio"] for row in second["curve"])
    assert json.loads((out / "config.json").read_text())["best"] == best
    policy = DistilledDispatch(out, name="mappo")
    scenario = get_scenario("S2A4")
    makespans = [run_policy(Simulation(scenario.load_map(), scenario.config, s), policy).makespan
                 for s in dev_split(scenario.id, 2)[0]]
    assert np.mean(makespans) == pytest.approx(best["S2A4-v0_makespan"], abs=1e-3)


def test_the_command_refuses_a_bad_recipe_or_seed_in_one_line(tmp_path, capsys):
    from warehouse_marl.cli import main

    recipe = tmp_path / "recipe.json"
    recipe.write_text(json.dumps({"algo": "ippo", "hidden": "wide"}))
    assert main(["train-marl", "--recipe", str(recipe), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(recipe) in err and "hidden must be an integer" in err
    assert main(["train-marl", "--seed", "1000", "--out", str(tmp_path / "run")]) == 2
    assert "seed must be an integer in [0, 999]" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()  # nothing half-written


def test_the_shipped_recipes_load():
    from warehouse_marl.policies.models import shipped_models_dir

    for algo in ("ippo", "mappo"):
        for track in ("paper", "lifelong"):
            config = MarlConfig.load(shipped_models_dir(algo) / track / "recipe.json")
            assert config.algo == algo and config.num_envs % len(config.scenarios) == 0


def test_sharded_sampling_is_the_same_in_this_process_and_in_worker_processes(tmp_path):
    import concurrent.futures

    def pool_mapper(fn, jobs):
        with concurrent.futures.ProcessPoolExecutor(max_workers=2) as pool:
            return list(pool.map(fn, *zip(*jobs)))

    config = MarlConfig(algo="ippo", **{**TINY, "decisions": 300, "num_envs": 6, "shards": 2})
    here = train_marl(config, tmp_path / "here", seed=3, progress=False)
    there = train_marl(config, tmp_path / "there", seed=3, progress=False, mapper=pool_mapper)
    assert _points(here["curve"]) == _points(there["curve"]) and len(here["curve"]) == 2
    with pytest.raises(ValueError, match="needs a recipe with shards"):
        train_marl(MarlConfig(**TINY), tmp_path / "none", seed=0, mapper=pool_mapper)
    assert not (tmp_path / "none").exists()
    with pytest.raises(ValueError, match="multiple of shards"):
        MarlConfig(**{**TINY, "shards": 2, "num_envs": 3})



def test_scenarios_one_network_cannot_read_together_are_refused_before_anything_is_written(tmp_path):
    with pytest.raises(ValueError, match=r"task slots differ \({'S2A4-v0': 20, 'W500A50-v0': 200}\)"):
        train_marl(MarlConfig(scenarios=("S2A4-v0", "W500A50-v0"), num_envs=2), tmp_path / "run")
    assert not (tmp_path / "run").exists()
