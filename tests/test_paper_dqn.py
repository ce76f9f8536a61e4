"""The trainer (`warehouse-marl train`) and the `paper-dqn` dispatch policy."""

import csv
import json

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("sb3_contrib")

import torch  # noqa: E402

from warehouse_marl.core import Decision  # noqa: E402
from warehouse_marl.core.scenarios import get_scenario  # noqa: E402
from warehouse_marl.evaluation import evaluate  # noqa: E402
from warehouse_marl.policies import make_policy  # noqa: E402
from warehouse_marl.policies.paper_dqn import GreedyDQN, PaperDQNPolicy, models_dir  # noqa: E402
from warehouse_marl.rl.train import TrainConfig, train, warm_start_steps  # noqa: E402


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def tiny_config(**changes):
    settings = dict(scenario="S1A2", timesteps=300, demo_transitions=200, eval_every=0, eval_seeds=1,
                    checkpoint_every=100, dqn={"learning_starts": 50, "buffer_size": 1000})
    return TrainConfig.for_recipe("cpu", **{**settings, **changes})


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    result = train(tiny_config(), out, progress=False, command="test")
    return out, result


@pytest.mark.slow
def test_training_writes_weights_config_logs_and_plot(tiny_run):
    out, result = tiny_run
    for name in ("model.pt", "config.json", "episodes.csv", "eval.csv", "figure3.png", "checkpoint.pt"):
        assert (out / name).is_file(), name
    meta = json.loads((out / "config.json").read_text())
    assert meta["scenario"] == "S1A2-v0" and meta["map"] == "S1" and meta["timesteps"] == 300
    assert meta["commands"] == ["test"] and meta["wall_s"] > 0
    assert "compact network instead of Table 1" in meta["aids"] and "egocentric view" in meta["aids"]
    assert meta["demonstrations"]["transitions"] == 200
    assert TrainConfig.from_dict(meta["train"]) == tiny_config()
    episodes = list(csv.DictReader((out / "episodes.csv").open()))
    assert episodes and {r["outcome"] for r in episodes} <= {"success", "conflict", "timeout"}
    assert [int(r["episode"]) for r in episodes] == list(range(1, len(episodes) + 1))
    assert 0 <= result["success"] <= 1 and result["requests"] > 0
    state = torch.load(out / "model.pt", weights_only=True)
    assert all(isinstance(v, torch.Tensor) for v in state.values())
    assert (out / "model.pt").stat().st_size < 20 * 2**20


@pytest.mark.slow
def test_resume_continues_and_refuses_other_arguments(tiny_run, tmp_path):
    out, _ = tiny_run
    before = len(list(csv.DictReader((out / "episodes.csv").open())))
    train(tiny_config(), out, resume=True, progress=False)  # the budget is spent: nothing more to learn
    assert len(list(csv.DictReader((out / "episodes.csv").open()))) == before
    with pytest.raises(ValueError, match="arguments differ"):
        train(tiny_config(seed=5), out, resume=True, progress=False)
    with pytest.raises(ValueError, match="below the 300 steps already done"):
        train(tiny_config(timesteps=200), out, resume=True, progress=False)


@pytest.mark.slow
def test_resume_extends_a_finished_run(tmp_path):
    out = tmp_path / "run"
    train(tiny_config(timesteps=200), out, progress=False, command="first")
    train(tiny_config(timesteps=300), out, resume=True, progress=False, command="second")
    meta = json.loads((out / "config.json").read_text())
    assert meta["timesteps"] == 300 and meta["commands"] == ["first", "second"]
    assert json.loads((out / "state.json").read_text())["timesteps"] == 300
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        train(tiny_config(), tmp_path / "empty", resume=True, progress=False)


@pytest.mark.slow
def test_warm_start_with_the_route_and_distance_channels_and_keep_best(tiny_run, tmp_path):
    source, _ = tiny_run
    out = tmp_path / "routes"
    config = tiny_config(timesteps=250, route_horizon=12, distance_channel=True, eval_every=100, dqn={
        "learning_starts": 50, "buffer_size": 1000, "exploration_initial_eps": 0.1})
    result = train(config, out, init_from=source, keep_best=True, progress=False, command="warm")
    meta = json.loads((out / "config.json").read_text())
    assert meta["route_horizon"] == 12 and meta["distance_channel"] and meta["model"] == "best"
    assert any("route channel" in aid for aid in meta["aids"]) and any("distance channel" in a for a in meta["aids"])
    assert meta["init_from"]["folder"] == str(source) and meta["init_from"]["timesteps"] == 300
    assert meta["init_from"]["init_from"] is None  # the source started from scratch
    rows = list(csv.DictReader((out / "eval.csv").open()))
    best = max(rows, key=lambda r: float(r["success"]))  # max keeps the earliest of ties
    assert meta["best_eval"]["timesteps"] == int(best["timesteps"]) == result["timesteps"]
    assert meta["model_eval"] == meta["best_eval"]
    shipped, kept = torch.load(out / "model.pt", weights_only=True), torch.load(out / "best.pt", weights_only=True)
    assert all(torch.equal(shipped[k], kept[k]) for k in shipped)
    model = GreedyDQN.load(out)
    assert model.env_kwargs["route_horizon"] == 12 and model.env_kwargs["distance_channel"]
    assert model.policy.observation_space.shape == (6, 110, 110) and model.rollout(
        get_scenario("S1A2").simulation(3).request)["outcome"] in ("success", "conflict", "timeout")
    with pytest.raises(ValueError, match="cannot be combined with --resume"):
        train(config, out, resume=True, init_from=source, progress=False)
    with pytest.raises(ValueError, match="cannot read config.json"):
        train(config, tmp_path / "other", init_from=tmp_path / "nowhere", progress=False)
    assert not (tmp_path / "other").exists()  # nothing half-written


@pytest.mark.slow
def test_training_with_shaping_runs(tmp_path):
    result = train(tiny_config(timesteps=150, shaping=0.05), tmp_path / "shaped", progress=False)
    meta = json.loads((tmp_path / "shaped" / "config.json").read_text())
    assert any("potential-based shaping" in aid for aid in meta["aids"]) and result["requests"] > 0


def test_train_config_validation_and_recipes():
    paper = TrainConfig.for_recipe("paper", timesteps=2_000_000)
    assert (paper.view, paper.mode, paper.demo_transitions, paper.dqn.arch) == ("global", "paper", 0, "paper")
    assert paper.dqn.exploration_fraction == pytest.approx(0.5)  # epsilon over 1e6 steps, as the paper
    assert paper.dqn.dueling and paper.dqn.double_q and paper.dqn.prioritized and paper.dqn.n_step == 1
    with pytest.raises(ValueError, match="TrainConfig.view"):
        TrainConfig(view="top")
    with pytest.raises(ValueError, match="route_horizon must be at most 31"):
        TrainConfig(route_horizon=40)
    with pytest.raises(ValueError, match="recipe must be"):
        TrainConfig.for_recipe("fast")


@pytest.mark.slow
def test_paper_dqn_policy_dispatches_a_replication(tiny_run):
    out, _ = tiny_run
    policy = PaperDQNPolicy(models={"S1": out})
    scenario = get_scenario("S1A2")
    decisions = []

    def recording(request):
        choice = policy(request)
        decisions.append((request, choice))
        return choice

    policy.reset(np.random.default_rng(0))
    metrics = scenario.simulation(7).run(recording)
    assert metrics.delivered == 20 and not metrics.truncated
    assert 0 <= policy.fallbacks <= policy.decisions == len(decisions)
    for request, choice in decisions:
        if isinstance(choice, Decision):  # a successful rollout: contiguous waypoints ending on the task's pickup
            cells = [tuple(request.positions[request.amr]), *choice.waypoints]
            assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 for a, b in zip(cells, cells[1:]))
            index = list(request.tasks.ids).index(choice.task)
            assert cells[-1] == tuple(request.tasks.pickups[index])


@pytest.mark.slow
def test_weights_only_reload_gives_identical_actions(tiny_run):
    out, _ = tiny_run
    a, b = GreedyDQN.load(out), GreedyDQN.load(out)
    obs = np.random.default_rng(0).integers(0, 256, size=(16, 4, 110, 110), dtype=np.uint8)
    assert [a.act(o) for o in obs] == [b.act(o) for o in obs]


def test_missing_model_is_a_clear_error(tmp_path):
    policy = PaperDQNPolicy(models={"S1": tmp_path})
    request = get_scenario("S1A2").simulation(0).request
    with pytest.raises(FileNotFoundError, match="paper-dqn has no model for map 'S1'"):
        policy.model_for(request)


@pytest.mark.skipif(not (models_dir() / "S1" / "model.pt").is_file(), reason="no shipped model")
def test_shipped_models_evaluate_with_fallback_counts():
    results = evaluate(["S1A2", "S2A4"], ["std", "paper-dqn"], replications=2, seed_set="dev", progress=False)
    for entry in results:
        dqn = entry["policies"]["paper-dqn"]
        assert 0 <= dqn["fallback_rate"] <= 1
        assert all(r["decisions"] >= 20 for r in dqn["per_replication"])
        assert "fallback_rate" not in entry["policies"]["std"]
    assert make_policy("paper-dqn").name == "paper-dqn"


def test_potential_shaping_telescopes():
    from warehouse_marl.core.experts import nearest_pickup_field
    from warehouse_marl.envs.dispatch import DispatchEnv
    from warehouse_marl.rl.wrappers import PotentialShaping

    plain = DispatchEnv(scenario="S2A3")
    shaped = PotentialShaping(DispatchEnv(scenario="S2A3"), scale=0.05, gamma=1.0)
    plain.reset(seed=4)
    shaped.reset(seed=4)
    start = nearest_pickup_field(plain.map, plain.state.pickups)[plain.agent_cell]
    total_plain = total_shaped = 0.0
    done = False
    while not done:
        action = plain.expert_action()
        _, r1, t1, u1, _ = plain.step(action)
        _, r2, t2, u2, _ = shaped.step(action)
        total_plain, total_shaped, done = total_plain + r1, total_shaped + r2, t1 or u1
        assert (t1, u1) == (t2, u2)
    # With gamma = 1 the shaping terms telescope to phi(end) - phi(start) = 0 - (-0.05 * start).
    assert total_shaped == pytest.approx(total_plain + 0.05 * start)


def test_expert_labels_are_the_experts_action_in_the_state_before_the_step():
    from warehouse_marl.envs.dispatch import DispatchEnv
    from warehouse_marl.rl.wrappers import ExpertLabels

    twin = DispatchEnv(scenario="S2A4", mode="des")
    labelled = ExpertLabels(DispatchEnv(scenario="S2A4", mode="des"), lambda env: env.unwrapped.planner_action())
    twin.reset(seed=2)
    labelled.reset(seed=2)
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(200):
        expected = twin.planner_action()
        action = int(rng.integers(4))  # the agent's own action: a label is needed exactly when it differs
        _, _, t1, u1, _ = twin.step(action)
        _, _, t2, u2, info = labelled.step(action)
        assert info["expert_action"] == expected and (t1, u1) == (t2, u2)
        checked += 1
        if t1 or u1:
            twin.reset()
            labelled.reset()
    assert checked == 200


@pytest.mark.slow
def test_training_with_labels_uses_them_in_the_margin_loss(tmp_path):
    config = tiny_config(timesteps=150, demo_transitions=0)
    assert config.expert == "planner" and config.label_transitions  # the cpu recipe
    train(config, tmp_path / "labelled", progress=False)
    meta = json.loads((tmp_path / "labelled" / "config.json").read_text())
    assert any("labels on every agent transition" in aid for aid in meta["aids"])
    with pytest.raises(ValueError, match="TrainConfig.expert"):
        TrainConfig(expert="oracle")
    with pytest.raises(ValueError, match="TrainConfig.near_penalty"):
        TrainConfig(near_penalty=-1.0)


def test_warm_start_steps_totals_a_chain_of_warm_starts():
    assert warm_start_steps(None) == 0
    assert warm_start_steps({"timesteps": 350}) == 350  # a record from before the nesting
    chain = {"timesteps": 350, "init_from": {"timesteps": 400, "init_from": None}}
    assert warm_start_steps(chain) == 750


@pytest.fixture(scope="module")
def second_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run2")
    train(tiny_config(seed=1), out, progress=False, command="second")
    return out


@pytest.mark.slow
def test_soup_is_the_mean_of_its_ingredients_and_records_them(tiny_run, second_run, tmp_path):
    from warehouse_marl.rl.soup import make_soup

    source, _ = tiny_run
    out = tmp_path / "soup"
    result = make_soup([source, second_run / "checkpoint.pt"], out, eval_seeds=1, command="soup")
    a = torch.load(source / "model.pt", weights_only=True)
    b = torch.load(second_run / "checkpoint.pt", weights_only=True)
    soup = torch.load(out / "model.pt", weights_only=True)
    assert soup.keys() == a.keys() and not all(torch.equal(a[k], b[k]) for k in a)
    assert all(torch.allclose(soup[k], (a[k] + b[k]) / 2, atol=1e-7) for k in a)
    meta = json.loads((out / "config.json").read_text())
    assert [r["weights"] for r in meta["soup"]] == [str(source / "model.pt"), str(second_run / "checkpoint.pt")]
    assert [r["timesteps"] for r in meta["soup"]] == [300, 300] and meta["soup"][1]["commands"] == ["second"]
    assert meta["soup"][0]["run_wall_s"] == round(json.loads((source / "config.json").read_text())["wall_s"], 1)
    assert meta["model_eval"] == result and meta["commands"] == ["soup"] and "model soup" in meta["aids"][-1]
    model = GreedyDQN.load(out)  # an ordinary model folder
    assert model.rollout(get_scenario("S1A2").simulation(3).request)["outcome"] in ("success", "conflict", "timeout")


@pytest.mark.slow
def test_soup_refuses_what_cannot_be_averaged(tiny_run, tmp_path):
    from warehouse_marl.rl.soup import make_soup

    source, _ = tiny_run
    other = tmp_path / "routes"
    train(tiny_config(timesteps=100, route_horizon=12), other, init_from=source, progress=False)
    out = tmp_path / "soup"
    with pytest.raises(ValueError, match="route_horizon is 12 where"):
        make_soup([source, other], out)
    with pytest.raises(ValueError, match="at least two"):
        make_soup([source], out)
    with pytest.raises(ValueError, match="the same weights as"):
        make_soup([source, source / "model.pt"], out)
    with pytest.raises(ValueError, match="no weights file"):
        make_soup([source, tmp_path / "nowhere"], out)
    assert not out.exists()  # nothing half-written
    with pytest.raises(ValueError, match="already holds a model.pt"):
        make_soup([source, other], other)


@pytest.mark.slow
def test_the_shield_keeps_rollouts_out_of_conflicts(tiny_run):
    from warehouse_marl.rl.held_out import evaluate_on_requests

    source, _ = tiny_run
    seeds = range(6)
    plain = evaluate_on_requests(GreedyDQN.load(source), "S1A2", seeds)
    shielded = evaluate_on_requests(GreedyDQN.load(source, shield=True), "S1A2", seeds)
    assert plain["conflict"] > 0 and shielded["conflict"] == 0 and shielded["requests"] == plain["requests"]
    assert make_policy("paper-dqn-shield").name == "paper-dqn-shield" and make_policy("paper-dqn-shield").shield
