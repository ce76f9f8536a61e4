"""The distilled dispatcher: candidate features, the scorer, the rollout's hook, the trainer and the policy."""

import collections
import csv
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")

import torch  # noqa: E402

from warehouse_marl.cli import main  # noqa: E402
from warehouse_marl.core import DispatchRequest, fork_count, std_task  # noqa: E402
from warehouse_marl.core.config import TrafficRules  # noqa: E402
from warehouse_marl.core.scenarios import custom_scenario, get_scenario  # noqa: E402
from warehouse_marl.envs import candidates  # noqa: E402
from warehouse_marl.envs.candidates import (  # noqa: E402
    CANDIDATE_FEATURES,
    CONTEXT_FEATURES,
    TIME_UNIT,
    CandidateEncoder,
)
from warehouse_marl.policies import make_policy  # noqa: E402
from warehouse_marl.policies.distilled import DistilledDispatch, models_dir  # noqa: E402
from warehouse_marl.policies.lookahead import Rollout  # noqa: E402
from warehouse_marl.rl.distill import train_dispatcher  # noqa: E402
from warehouse_marl.rl.distill_config import DistillConfig  # noqa: E402
from warehouse_marl.rl.distill_data import ScorerPolicy  # noqa: E402
from warehouse_marl.rl.pt_reader import read_pt_arrays  # noqa: E402
from warehouse_marl.rl.scorer import NumpyScorer, stack_members  # noqa: E402
from warehouse_marl.rl.scorer_files import load_scorer  # noqa: E402
from warehouse_marl.rl.scorer_model import CandidateScorer, numpy_state  # noqa: E402

HELD_OUT_MAP = Path(__file__).resolve().parent.parent / "baselines" / "distilled" / "S2H.txt"


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def requests_of(scenario_id, seed, count):
    """The first ``count`` requests of an STD replication."""
    sim = get_scenario(scenario_id).simulation(seed)
    out = []
    while sim.request is not None and len(out) < count:
        out.append(sim.request)
        sim.dispatch(std_task(sim.request))
    return out


# ----------------------------------------------------------------------------- features
@pytest.mark.parametrize("scenario_id", ["S1A2", "S2A4"])
def test_encoder_rows_follow_the_request(scenario_id):
    encoder = CandidateEncoder()
    for request in requests_of(scenario_id, 3, 8):
        ids, rows, context = encoder.encode(request)
        assert ids.tolist() == request.tasks.ids.tolist()
        assert rows.shape == (len(ids), len(CANDIDATE_FEATURES)) and rows.dtype == np.float32
        assert context.shape == (len(CONTEXT_FEATURES),)
        assert np.isfinite(rows).all() and np.isfinite(context).all()
        steps = request.distances_to_pickups() / request.config.speed_cells / TIME_UNIT
        np.testing.assert_allclose(rows[:, CANDIDATE_FEATURES.index("approach")], steps, rtol=1e-6)
        nearest = rows[:, CANDIDATE_FEATURES.index("is_nearest")]
        assert nearest.sum() == 1 and int(ids[np.argmax(nearest)]) == std_task(request)


def test_encoder_gives_the_features_asked_for():
    request = requests_of("S2A4", 3, 6)[-1]
    _, every, context = CandidateEncoder().encode(request)
    _, first, first_context = CandidateEncoder(CANDIDATE_FEATURES[:20]).encode(request)
    np.testing.assert_array_equal(first, every[:, :20])
    np.testing.assert_array_equal(first_context, context)
    _, two, _ = CandidateEncoder(["first_hold", "approach"]).encode(request)
    np.testing.assert_array_equal(two, every[:, [CANDIDATE_FEATURES.index("first_hold"), 0]])
    with pytest.raises(ValueError, match="unknown candidate feature 'teleport'"):
        CandidateEncoder(["approach", "teleport"])
    with pytest.raises(ValueError, match="repeat a name"):
        CandidateEncoder(["approach", "approach"])


def first_requester_hold(request, task):
    """Sub-steps from the request to the first traffic hold of the requester after dispatching ``task``, then STD
    (``None``: none before the end of the replication)."""
    sim = request.fork()
    sim.dispatch(int(task))
    while True:
        held = [e for e in sim.events if e[3] == "hold" and request.amr in (e[1], e[2])]
        if held or sim.request is None:
            break
        sim.dispatch(std_task(sim.request))
    return held[0][0] - request.time * request.config.speed_cells if held else None


@pytest.mark.parametrize("rules", [None, TrafficRules(handling_contacts="hold"),
                                   TrafficRules(parked_contacts="hold", radius_ft=6.0)], ids=["v0", "handling", "parked"])
def test_hold_features_predict_the_simulations_first_hold(rules):
    """With two AMRs the other's plan is known to the end of its task and nothing else moves: the first hold the
    features predict before then is the simulation's first hold of the requester, to the sub-step, and where
    they predict none the simulation holds it at no sub-step before then."""
    scenario = get_scenario("S1A2") if rules is None else custom_scenario(
        Path(__file__).resolve().parent.parent / "maps" / "S1.txt", 2, traffic=rules)
    hold = CANDIDATE_FEATURES.index("holds_approach"), CANDIDATE_FEATURES.index("holds_carry")
    first, predicted, checked = CANDIDATE_FEATURES.index("first_hold"), 0, 0
    encoder = CandidateEncoder()
    for seed in (1, 2, 3):
        sim = scenario.simulation(seed)
        while sim.request is not None:
            request = sim.request
            ids, rows, _ = encoder.encode(request)
            sp = request.config.speed_cells
            known = int(candidates._other_plans(request, 10**4).at[0])  # sub-steps of the other AMR's plan
            for k, task in enumerate(ids):
                at = round(float(rows[k, first]) * TIME_UNIT * sp)
                actual = first_requester_hold(request, task)
                if rows[k, hold[0]] + rows[k, hold[1]] > 0 and at < known:
                    assert actual == at, (seed, request.time, int(task))
                    predicted += 1
                else:
                    assert actual is None or actual >= min(known, at), (seed, request.time, int(task))
                checked += 1
            sim.dispatch(std_task(request))
    assert predicted >= 10 and checked > predicted


def test_encoder_rejects_a_request_without_timers():
    full = requests_of("S1A2", 1, 1)[0]
    bare = DispatchRequest(time=0, amr=0, positions=full.positions, cells=full.cells, states=full.states,
                           held=full.held, routes=full.routes, tasks=full.tasks, map=full.map,
                           route_table=full.route_table)
    with pytest.raises(ValueError, match=r"DispatchRequest.*timers"):
        CandidateEncoder().encode(bare)


# ----------------------------------------------------------------------------- the scorer
def test_numpy_scorer_equals_the_torch_network():
    torch.manual_seed(1)
    model = CandidateScorer(len(CANDIDATE_FEATURES) + len(CONTEXT_FEATURES), 16)
    with torch.no_grad():
        model.in_mean.uniform_(-1, 1)
        model.in_std.uniform_(0.5, 2)
    scorer = NumpyScorer(numpy_state(model))
    _, rows, context = CandidateEncoder().encode(requests_of("S2A3", 2, 1)[0])
    x = np.concatenate([rows, np.broadcast_to(context, (len(rows), len(context)))], axis=1)
    with torch.no_grad():
        expected = model(torch.as_tensor(x[None], dtype=torch.float32))[0].numpy()
    np.testing.assert_allclose(scorer.scores(rows, context), expected, rtol=1e-4, atol=1e-5)


def test_an_ensemble_scores_the_mean_of_its_members():
    torch.manual_seed(2)
    models = [CandidateScorer(len(CANDIDATE_FEATURES) + len(CONTEXT_FEATURES), 16) for _ in range(3)]
    ensemble = NumpyScorer(stack_members([numpy_state(m) for m in models]))
    assert ensemble.members == 3 and ensemble.hidden == 16
    _, rows, context = CandidateEncoder().encode(requests_of("S2A4", 3, 1)[0])
    x = torch.as_tensor(np.concatenate([rows, np.broadcast_to(context, (len(rows), len(context)))], axis=1)[None],
                        dtype=torch.float32)
    with torch.no_grad():
        expected = np.mean([m(x)[0].numpy() for m in models], axis=0)
    np.testing.assert_allclose(ensemble.scores(rows, context), expected, rtol=1e-4, atol=1e-5)
    with torch.no_grad():
        np.testing.assert_allclose(ensemble.member(2).scores(rows, context), models[2](x)[0].numpy(), rtol=1e-4,
                                   atol=1e-5)
    with pytest.raises(ValueError, match="single network"):
        ensemble.last_hidden(rows, context)
    with pytest.raises(ValueError, match="differ in the shape of 'in_mean'"):
        stack_members([numpy_state(models[0]), numpy_state(CandidateScorer(5, 16))])


def test_numpy_scorer_checks_its_tensors():
    state = numpy_state(CandidateScorer(len(CANDIDATE_FEATURES) + len(CONTEXT_FEATURES), 8))
    with pytest.raises(ValueError, match="lack the tensors"):
        NumpyScorer({k: v for k, v in state.items() if k != "head.0.weight"})
    with pytest.raises(ValueError, match="'enc.2.bias' has shape"):
        NumpyScorer({**state, "enc.2.bias": np.zeros(3)})
    with pytest.raises(ValueError, match="the encoder gives 5"):
        NumpyScorer(state, num_inputs=5)
    with pytest.raises(ValueError, match="'enc.0.weight' has 1 dimensions, expected 2"):
        NumpyScorer({**state, "enc.0.weight": np.zeros(3)})


# ----------------------------------------------------------------------------- the rollout's hook
@pytest.mark.parametrize("settings", [{}, {"jitter": 2, "samples": 3}])
def test_candidate_values_hold_the_rollouts_choice(settings):
    rollout = Rollout(**settings)
    for request in requests_of("S2A4", 4, 5):
        values = rollout.candidate_values(request)
        assert list(values) == rollout.candidate_tasks(request)
        assert rollout(request) == min(values, key=values.get)
        assert rollout.candidate_values(request) == values  # deterministic: the draws are seeded by the request


def test_jittered_values_are_the_same_compiled_or_not(monkeypatch):
    """The kernel's delays and the Python simulation's holds give the same means."""
    requests = requests_of("S1A2", 3, 4)
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "0")
    python = [Rollout(jitter=3, samples=2).candidate_values(r) for r in requests]
    monkeypatch.setenv("WAREHOUSE_MARL_JIT", "1")
    assert [Rollout(jitter=3, samples=2).candidate_values(r) for r in requests] == python
    exact = [Rollout().candidate_values(r) for r in requests]
    assert exact != python and all(isinstance(v[0], int) for e in exact for v in e.values())


@pytest.mark.parametrize("kwargs, match", [
    ({"jitter": -1}, "jitter must be an integer >= 0"), ({"samples": 0}, "samples must be an integer >= 1"),
    ({"samples": 4}, "needs jitter > 0"), ({"jitter": 2, "base": "random"}, "needs the STD base"),
    ({"jitter": 1.5}, "jitter must be an integer"),
])
def test_rollout_rejects_bad_jitter_settings(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Rollout(**kwargs)


# ----------------------------------------------------------------------------- the trainer
def tiny(**changes):
    settings = dict(scenarios=("S1A2-v0",), rounds=2, seeds_per_round=2, epochs=1, eval_seeds=2, workers=1,
                    hidden=8, teacher_jitter=0, teacher_samples=1,  # the teacher: make_policy("rollout")
                    refit_members=0)
    return DistillConfig(**{**settings, **changes})


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("distill")
    meta = train_dispatcher(tiny(rounds=1), out, make_policy("rollout"), progress=False, command="test")
    first = json.loads((out / "config.json").read_text())
    meta = train_dispatcher(tiny(), out, make_policy("rollout"), resume=True, progress=False, command="test")
    return out, first, meta


def test_training_writes_a_resumable_run(tiny_run):
    out, first, meta = tiny_run
    for name in ("model.pt", "config.json", "rounds.csv", "learning_curve.png", "checkpoint.pt", "data/round_0.npz",
                 "data/round_1.npz"):
        assert (out / name).is_file(), name
    with (out / "rounds.csv").open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert [int(r["round"]) for r in rows] == [0, 1]  # the resumed run went on from round 1
    assert int(rows[1]["labels"]) > int(rows[0]["labels"]) > 0  # round 1 added the learner's states
    assert first["training_cost"]["replications"] == 2 and meta["training_cost"]["replications"] == 4
    assert meta["best_round"] in (0, 1) and 0.5 < meta["dev_eval"]["mean"] < 1.5
    assert meta["training_cost"]["rollout_labels"] == int(rows[1]["labels"])
    assert {(out / name).stat().st_mode & 0o777 for name in ("model.pt", "checkpoint.pt")} == {0o644}


def test_a_jittered_teacher_trains_and_counts_its_continuations(tmp_path):
    config = tiny(rounds=1, teacher_jitter=2, teacher_samples=3)
    meta = train_dispatcher(config, tmp_path, Rollout(jitter=2, samples=3), progress=False)
    cost = meta["training_cost"]
    # one fork of each request, then 3 per candidate
    assert cost["forks"] > 3 * cost["rollout_labels"] and (cost["forks"] - cost["rollout_labels"]) % 3 == 0
    assert meta["config"]["teacher_jitter"] == 2 and cost["sim_steps"] > 0


def test_a_teacher_unlike_the_config_is_refused(tmp_path):
    with pytest.raises(ValueError, match="not the config's teacher_jitter"):
        train_dispatcher(tiny(teacher_jitter=2, teacher_samples=8), tmp_path, make_policy("rollout"), progress=False)


def test_model_is_weights_only_and_dispatches(tiny_run):
    out, _, _ = tiny_run
    state = torch.load(out / "model.pt", weights_only=True)
    assert all(isinstance(v, torch.Tensor) for v in state.values())
    policy = DistilledDispatch(out)
    metrics = get_scenario("S1A2").run(policy, 11)
    assert metrics.delivered == 20 and policy.decisions == 20


def test_a_finished_run_resumes_into_its_refit(tmp_path):
    """Resuming a run whose rounds are done, with ``refit_members``, runs only the refit: a fresh ensemble on
    the run's labels, which ships (stacked tensors, loaded by the policy) and is scored on the dev seeds."""
    train_dispatcher(tiny(rounds=1), tmp_path, make_policy("rollout"), progress=False)
    meta = train_dispatcher(tiny(rounds=1, refit_members=2, refit_epochs=1), tmp_path, make_policy("rollout"),
                            resume=True, progress=False)
    with (tmp_path / "rounds.csv").open(newline="") as handle:
        assert len(list(csv.DictReader(handle))) == 1  # no new round
    assert meta["shipped"] == "refit ensemble of 2" and meta["refit"]["labels"] == meta["training_cost"]["rollout_labels"]
    assert meta["dev_eval"]["mean"] == meta["refit"]["dev_ratio"]
    state = torch.load(tmp_path / "model.pt", weights_only=True)
    assert state["enc.0.weight"].shape[0] == 2 and not torch.equal(state["enc.0.weight"][0], state["enc.0.weight"][1])
    policy = DistilledDispatch(tmp_path)
    assert policy.scorer.members == 2 and get_scenario("S1A2").run(policy, 11).delivered == 20
    with pytest.raises(ValueError, match="done its 1 rounds and its refit"):
        train_dispatcher(tiny(rounds=1, refit_members=2, refit_epochs=1), tmp_path, make_policy("rollout"),
                         resume=True, progress=False)
    # the same computation as a straight run with the refit (how the shipped model was made: rounds, then --resume)
    straight = tmp_path / "straight"
    train_dispatcher(tiny(rounds=1, refit_members=2, refit_epochs=1), straight, make_policy("rollout"), progress=False)
    again = torch.load(straight / "model.pt", weights_only=True)
    assert state.keys() == again.keys() and all(torch.equal(state[k], again[k]) for k in state)


def test_a_finished_or_foreign_run_is_refused(tiny_run, tmp_path):
    out, _, _ = tiny_run
    with pytest.raises(ValueError, match="holds a run"):
        train_dispatcher(tiny(), out, make_policy("rollout"), progress=False)
    with pytest.raises(ValueError, match="done its 2 rounds"):
        train_dispatcher(tiny(), out, make_policy("rollout"), resume=True, progress=False)
    with pytest.raises(ValueError, match="differs from this one"):
        train_dispatcher(tiny(rounds=3, temperature=5.0), out, make_policy("rollout"), resume=True, progress=False)
    with pytest.raises(ValueError, match="no checkpoint"):
        train_dispatcher(tiny(), tmp_path / "new", make_policy("rollout"), resume=True, progress=False)
    old = tmp_path / "old"  # a checkpoint whose config does not list the features its scorer saw
    shutil.copytree(out, old)
    ckpt = torch.load(old / "checkpoint.pt", weights_only=True)
    config = {k: v for k, v in json.loads(ckpt["config"]).items() if k != "features"}
    torch.save({**ckpt, "config": json.dumps(config)}, old / "checkpoint.pt")
    with pytest.raises(ValueError, match=r"checkpoint.pt: DistillConfig.features: missing"):
        train_dispatcher(tiny(rounds=3), old, make_policy("rollout"), resume=True, progress=False)


@pytest.mark.parametrize("change, match", [
    ({"rounds": 0}, "DistillConfig.rounds"), ({"beta": 1.5}, "DistillConfig.beta"),
    ({"temperature": 0.0}, "DistillConfig.temperature"), ({"scenarios": ()}, "at least one scenario"),
    ({"seed": -1}, "DistillConfig.seed"), ({"workers": True}, "DistillConfig.workers"),
    ({"teacher_jitter": -1}, "DistillConfig.teacher_jitter"), ({"teacher_samples": 3}, "needs teacher_jitter > 0"),
    ({"features": ("approach", "teleport")}, "DistillConfig.features: unknown candidate feature 'teleport'"),
    ({"refit_members": -1}, "DistillConfig.refit_members"), ({"refit_clip": 0.0}, "DistillConfig.refit_clip"),
])
def test_config_rejects_bad_values(change, match):
    with pytest.raises(ValueError, match=match):
        tiny(**change)


def test_a_model_trains_and_loads_on_its_own_features(tmp_path):
    """A model trained on some of the features dispatches on exactly those; its config reads back, and a config
    that does not list its features is an error naming the field."""
    features = CANDIDATE_FEATURES[:20]
    config = tiny(rounds=1, features=features)
    assert DistillConfig.from_dict(config.to_dict()) == config
    with pytest.raises(ValueError, match="DistillConfig.features: missing"):
        DistillConfig.from_dict({k: v for k, v in config.to_dict().items() if k != "features"})
    meta = train_dispatcher(config, tmp_path, make_policy("rollout"), progress=False)
    assert meta["candidate_features"] == list(features)
    policy = DistilledDispatch(tmp_path)
    assert policy.encoder.features == features and policy.scorer.num_inputs == 20 + len(CONTEXT_FEATURES)
    assert get_scenario("S1A2").run(policy, 11).delivered == 20


def test_cli_rejects_bad_values(capsys, tmp_path):
    assert main(["train-dispatcher", "--out", str(tmp_path), "--beta", "2"]) == 2
    err = capsys.readouterr().err
    assert "DistillConfig.beta" in err and len(err.strip().splitlines()) == 1
    assert main(["train-dispatcher", "--out", str(tmp_path), "--scenario", "nope"]) == 2
    capsys.readouterr()
    assert main(["train-dispatcher", "--out", str(tmp_path), "--teacher-jitter", "0", "--teacher-samples", "3"]) == 2
    assert "teacher_samples > 1 needs teacher_jitter > 0" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing written


# ----------------------------------------------------------------------------- loading a model
def test_load_scorer_errors_name_the_file(tiny_run, tmp_path):
    out, _, _ = tiny_run
    with pytest.raises(FileNotFoundError, match="config.json"):
        load_scorer(tmp_path)
    bad = tmp_path / "bad"
    shutil.copytree(out, bad, ignore=shutil.ignore_patterns("data", "checkpoint.pt"))
    (bad / "model.pt").write_text("not a weights file")
    with pytest.raises(ValueError, match="model.pt: not a weights file"):
        load_scorer(bad)
    shutil.copy(out / "model.pt", bad / "model.pt")
    config = json.loads((bad / "config.json").read_text())
    (bad / "config.json").write_text(json.dumps({**config, "arch": "other"}))
    with pytest.raises(ValueError, match="arch is 'other'"):
        load_scorer(bad)
    (bad / "config.json").write_text(json.dumps({**config, "candidate_features": ["approach", "teleport"]}))
    with pytest.raises(ValueError, match="config.json: candidate_features: unknown candidate feature 'teleport'"):
        load_scorer(bad)
    (bad / "config.json").write_text(json.dumps({**config, "candidate_features": ["approach"]}))
    with pytest.raises(ValueError, match="model.pt: scorer takes .* inputs, the encoder gives 11"):
        load_scorer(bad)
    (bad / "config.json").write_text(json.dumps(config))
    state = torch.load(out / "model.pt", weights_only=True)
    torch.save({**state, "enc.0.weight": torch.zeros(8, 3)}, bad / "model.pt")
    with pytest.raises(ValueError, match="model.pt: scorer"):
        load_scorer(bad)


# ----------------------------------------------------------------------------- reading model.pt without torch
def test_the_numpy_reader_reads_the_shipped_model_as_torch_does():
    path = models_dir() / "model.pt"
    ours, theirs = read_pt_arrays(path), torch.load(path, weights_only=True)
    assert list(ours) == list(theirs)
    for name, tensor in theirs.items():
        expected = tensor.numpy()
        assert ours[name].dtype == expected.dtype and ours[name].shape == expected.shape, name
        np.testing.assert_array_equal(ours[name], expected)
    scorer, config = load_scorer(models_dir())
    assert scorer.members == 4
    _, rows, context = CandidateEncoder(config["candidate_features"]).encode(requests_of("S2A4", 3, 1)[0])
    np.testing.assert_array_equal(scorer.scores(rows, context), NumpyScorer(theirs).scores(rows, context))


def test_the_numpy_reader_reads_views_shared_storages_and_dtypes(tmp_path):
    base = torch.arange(24, dtype=torch.float64).reshape(4, 6)
    state = collections.OrderedDict(
        transposed=base.t(), window=base[1:, 2:4], again=base, scalar=torch.tensor(3.5), empty=torch.zeros(0, 3),
        int64=torch.tensor([1, -2]), int32=torch.tensor([7], dtype=torch.int32), bool=torch.tensor([True, False]),
        half=torch.ones(3, dtype=torch.float16), uint8=torch.tensor([255], dtype=torch.uint8),
    )
    torch.save(state, tmp_path / "views.pt")
    ours = read_pt_arrays(tmp_path / "views.pt")
    assert list(ours) == list(state)
    for name, tensor in state.items():
        assert ours[name].dtype == tensor.numpy().dtype and ours[name].shape == tuple(tensor.shape), name
        np.testing.assert_array_equal(ours[name], tensor.numpy())
    assert ours["again"].flags.owndata and not np.shares_memory(ours["again"], ours["transposed"])


@pytest.mark.parametrize("obj, match", [
    (torch.nn.Linear(2, 2), "holds torch.nn.modules.linear.Linear, which the numpy reader does not build"),
    ({"w": torch.nn.Parameter(torch.ones(2))}, "holds torch._utils._rebuild_parameter"),
    ({"w": torch.ones(2, dtype=torch.bfloat16)}, "holds torch.BFloat16Storage"),
    ([torch.ones(2)], "holds a list, not a state_dict of named tensors"),
    ({}, "holds a dict, not a state_dict of named tensors"),
    ({"w": 3}, "holds a dict, not a state_dict of named tensors"),
], ids=["module", "parameter", "bfloat16", "list", "empty", "not-a-tensor"])
def test_the_numpy_reader_refuses_anything_but_named_tensors(tmp_path, obj, match):
    path = tmp_path / "weights.pt"
    torch.save(obj, path)
    with pytest.raises(ValueError, match=f"^{re.escape(str(path))}: {re.escape(match)}"):
        read_pt_arrays(path)


def test_the_numpy_reader_names_the_file_of_a_damaged_one(tmp_path):
    raw = (models_dir() / "model.pt").read_bytes()
    for name, content in (("text.pt", b"not a weights file"), ("half.pt", raw[: len(raw) // 2]),
                          ("flipped.pt", raw[:500_000] + bytes([raw[500_000] ^ 0xFF]) + raw[500_001:])):
        (tmp_path / name).write_bytes(content)
        with pytest.raises(ValueError, match=f"^{re.escape(str(tmp_path / name))}: not a weights file written by"):
            read_pt_arrays(tmp_path / name)
    with pytest.raises(ValueError, match="missing.pt: cannot read the weights file"):
        read_pt_arrays(tmp_path / "missing.pt")


def test_the_distilled_policy_runs_without_torch():
    """With torch blocked, ``make_policy("distilled")`` loads and gives the metrics of the same weights loaded by
    torch."""
    code = """
import json, sys
sys.modules["torch"] = None  # any import of torch fails
from warehouse_marl import get_scenario, make_policy
policy = make_policy("distilled")
print(json.dumps([get_scenario("S2A4").run(policy, seed).summary() for seed in (1, 2)]))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    config = json.loads((models_dir() / "config.json").read_text())
    policy = ScorerPolicy(NumpyScorer(torch.load(models_dir() / "model.pt", weights_only=True)),
                          CandidateEncoder(config["candidate_features"]))
    with_torch = [get_scenario("S2A4").run(policy, seed).summary() for seed in (1, 2)]
    assert json.loads(out.stdout) == json.loads(json.dumps(with_torch))


# ----------------------------------------------------------------------------- the shipped model
def test_shipped_model_dispatches_without_look_ahead():
    assert (models_dir() / "model.pt").is_file()
    policy = make_policy("distilled")
    before = fork_count()
    for scenario in (get_scenario("S2A4"), custom_scenario(HELD_OUT_MAP, 3)):
        metrics = scenario.run(policy, 5)
        assert metrics.delivered == 20 and not metrics.truncated and policy.decisions == 20
    assert fork_count() == before  # no fork, no look-ahead


def test_shipped_model_is_deterministic():
    scenario = get_scenario("S1A2")
    assert scenario.run(make_policy("distilled"), 8).summary() == scenario.run(make_policy("distilled"), 8).summary()


def test_the_refit_benchmark_scores_fresh_fits_of_a_runs_labels(tiny_run, capsys, monkeypatch):
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parent.parent / "benchmarks"))
    import distilled_refit

    out, _, _ = tiny_run
    distilled_refit.main(["--run", str(out), "--clip", "none,30", "--members", "2", "--epochs", "1", "--dev", "2",
                          "--baseline", str(out), "--workers", "1"])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("2 rounds of labels") and len(lines) == 2 + 1 + 2 * 3
    assert lines[-1].startswith("clip 30, ensemble of 2") and lines[3].startswith("clip none, member 0")
    ratios = [float(v) for line in lines[2:] for v in line.split()[-2:]]
    assert all(0.5 < r < 1.5 for r in ratios)


def test_the_es_benchmark_starts_from_the_shipped_model(capsys, monkeypatch):
    """Zero offsets are the shipped scorer (its first member), choice for choice; one tiny generation runs and
    reports on dev seeds."""
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parent.parent / "benchmarks"))
    import distilled_es

    scenario = get_scenario("S2A4")
    scorer, config = distilled_es.shipped()
    shipped = ScorerPolicy(scorer, CandidateEncoder(config["candidate_features"]))
    for seed in (3, 4):
        ours = scenario.simulation(seed).run(distilled_es.OffsetScorerPolicy(np.zeros(scorer.hidden + scorer.num_inputs)))
        assert ours.summary() == scenario.simulation(seed).run(shipped).summary()
    distilled_es.main(["--generations", "1", "--seeds", "2", "--pairs", "1", "--dev", "2", "--workers", "1"])
    out = capsys.readouterr().out
    assert out.count("dev ratio") == 2 and "generation 1: batch mean" in out
