"""The paper's DQN as a dispatch policy (``make_policy("paper-dqn")``).

When an AMR asks for a task, the dispatching-agent env
(:class:`~warehouse_marl.envs.dispatch.DispatchEnv`) is built from the live
request and the DQN drives the dispatching agent greedily until it reaches a
candidate pickup: that task is the choice, and the path it took becomes the
waypoints the AMR follows (the paper's Section 3.1). If the rollout fails (it
runs onto an active AMR, or 100 steps pass), the policy falls back to STD and
counts it in :attr:`PaperDQNPolicy.fallbacks`. An AMR already standing on a
pickup takes that task (no rollout needed; not a fallback). The rollout is
:meth:`warehouse_marl.rl.greedy.GreedyDQN.rollout`.

``paper-dqn-shield`` (ours) is the same model behind a one-step shield: at
each step of the rollout it takes the best action by the DQN's Q-values among
those that do not run into an active AMR on the next step
(:meth:`DispatchEnv.conflict_free_moves`, exact because the active AMRs'
routes are known), and the greedy one if every action would. It shows how
much of the DQN's shortfall is conflicts; ``paper-dqn`` stays the paper's
greedy rollout.

Models are a weights file (the online net's ``state_dict``, loaded with
``torch.load(weights_only=True)``; never a pickle) and a ``config.json`` next
to it, in ``baselines/paper_dqn/<map name>/``, shipped inside the wheel. Needs
torch, stable-baselines3 and sb3-contrib (``pip install "warehouse-marl[rl]"``).
"""

from __future__ import annotations

from pathlib import Path

from warehouse_marl.core import DispatchRequest
from warehouse_marl.policies.agent_episode import AgentEpisodeDispatch
from warehouse_marl.policies.models import shipped_models_dir
from warehouse_marl.rl.greedy import GreedyDQN  # also importable from here, where it used to live


def models_dir() -> Path:
    """The folder of the shipped models (inside the installed package, or the checkout's ``baselines/paper_dqn``)."""
    return shipped_models_dir("paper_dqn")


class PaperDQNPolicy(AgentEpisodeDispatch):
    """The ``paper-dqn`` dispatcher: a greedy DQN rollout per request, STD on failure.

    Args:
        models: ``{map name: folder}``; default: the shipped models in :func:`models_dir`.
        shield: Roll out behind the one-step conflict shield (``paper-dqn-shield``; module docstring).

    Attributes:
        fallbacks: Requests answered by STD because the rollout failed, this replication.
        decisions: Requests answered, this replication.
    """

    name = "paper-dqn"

    def __init__(self, models: dict[str, str | Path] | None = None, shield: bool = False):
        super().__init__()
        self.shield = shield
        if shield:
            self.name = "paper-dqn-shield"
        self._model_dirs = {k: Path(v) for k, v in (models or {}).items()}
        self._models: dict[str, GreedyDQN] = {}

    def model_for(self, request: DispatchRequest) -> GreedyDQN:
        """The model trained for the request's map, loaded on first use."""
        name = request.map.name
        if name not in self._models:
            folder = self._model_dirs.get(name, models_dir() / name)
            if not (folder / "model.pt").is_file():
                raise FileNotFoundError(
                    f"paper-dqn has no model for map {name!r} (looked in {folder}); train one with "
                    f"'warehouse-marl train --scenario ... --out {folder}'"
                )
            self._models[name] = GreedyDQN.load(folder, shield=self.shield)
        return self._models[name]

    def drive(self, request: DispatchRequest) -> dict:
        return self.model_for(request).rollout(request)
