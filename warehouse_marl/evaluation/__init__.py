"""Evaluation: published seed sets, the replication runner, summary statistics and the submission harness.

``evaluate(["S2A4"], ["std", "random"], 100)`` runs both policies on the first
100 official seeds of S2A4 and returns plain data; ``paired_difference`` gives
the paper's "Diff." with its std and a 95% t confidence interval.
``run_policy_file`` scores a submission's policy file in contained worker
processes (:mod:`.harness`, :mod:`.worker`, :mod:`.wire`, :mod:`.policy_file`).
"""

from warehouse_marl.core.seeds import (
    DEV_SEEDS,
    OFFICIAL_SEEDS,
    SEED_SETS,
    SEEDS_PER_SET,
    TRAINING_SEED_BASE,
    all_seeds,
    is_training_seed,
    scenario_name,
    seeds_for,
    training_seeds,
)
from warehouse_marl.evaluation.harness import PolicyHarness, SandboxResult, run_policy_file
from warehouse_marl.evaluation.limits import Limits
from warehouse_marl.evaluation.rejection import SubmissionRejected
from warehouse_marl.evaluation.runner import MEASURES, evaluate, run_replication
from warehouse_marl.evaluation.stats import (
    PairedDifference,
    json_safe,
    mean,
    paired_difference,
    sample_std,
    summarize,
    t_cdf,
    t_quantile,
    t_sf,
)
from warehouse_marl.evaluation.worker import DEFAULT_MEMORY_LIMIT

__all__ = [
    "DEFAULT_MEMORY_LIMIT", "DEV_SEEDS", "MEASURES", "OFFICIAL_SEEDS", "SEED_SETS", "SEEDS_PER_SET",
    "TRAINING_SEED_BASE", "Limits", "PairedDifference", "PolicyHarness", "SandboxResult", "SubmissionRejected",
    "all_seeds", "evaluate", "is_training_seed", "json_safe", "mean", "paired_difference", "run_policy_file",
    "run_replication", "sample_std", "scenario_name", "seeds_for", "summarize", "t_cdf", "t_quantile", "t_sf",
    "training_seeds",
]
