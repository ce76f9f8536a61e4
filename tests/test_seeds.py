"""Seed sets: sizes, disjointness, stability; and no global RNG anywhere in the package."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import pytest

from warehouse_marl.core import seeds as seeds_mod
from warehouse_marl.core.scenarios import scenario_ids
from warehouse_marl.core.seeds import (
    DEV_SEEDS,
    OFFICIAL_SEEDS,
    SEEDS_PER_SET,
    TRAINING_SEED_BASE,
    all_seeds,
    is_training_seed,
    scenario_name,
    seeds_for,
    training_seeds,
)

PAPER = ("S1A2", "S2A3", "S2A4")
PACKAGE = Path(seeds_mod.__file__).resolve().parents[1]


def _published():
    return [s for table in (OFFICIAL_SEEDS, DEV_SEEDS) for seeds in table.values() for s in seeds]


def test_every_paper_scenario_has_100_official_and_100_dev_seeds():
    assert set(OFFICIAL_SEEDS) == set(DEV_SEEDS) == set(PAPER)
    for name in PAPER:
        for table in (OFFICIAL_SEEDS, DEV_SEEDS):
            seeds = table[name]
            assert isinstance(seeds, tuple) and len(seeds) == SEEDS_PER_SET == 100
            assert all(type(s) is int and 1 <= s < 2**31 for s in seeds)


def test_registered_scenarios_have_published_seeds():
    for sid in scenario_ids():
        assert scenario_name(sid) in OFFICIAL_SEEDS


def test_all_published_seeds_distinct_so_official_and_dev_disjoint():
    published = _published()
    assert len(set(published)) == len(published) == 600
    official = {s for seeds in OFFICIAL_SEEDS.values() for s in seeds}
    dev = {s for seeds in DEV_SEEDS.values() for s in seeds}
    assert not official & dev


def test_training_seeds_disjoint_from_evaluation_seeds():
    assert max(_published()) < TRAINING_SEED_BASE == 2**31
    assert training_seeds(3) == range(2**31, 2**31 + 3)
    assert list(training_seeds(2, start=10)) == [2**31 + 10, 2**31 + 11]
    assert all(is_training_seed(s) for s in training_seeds(1000, start=12345))
    assert not any(is_training_seed(s) for s in _published())
    assert not set(training_seeds(100)) & set(all_seeds("tinyA2-v0", "official"))
    with pytest.raises(ValueError):
        training_seeds(-1)
    with pytest.raises(ValueError):
        training_seeds(1, start=-1)


def test_published_seeds_are_stable():
    # Pinned: these literals are data; a change invalidates every reported result.
    assert OFFICIAL_SEEDS["S1A2"][:2] == (1205762772, 1146966802)
    assert OFFICIAL_SEEDS["S2A4"][:2] == (1995114422, 497331500)
    assert DEV_SEEDS["S2A3"][:2] == (1860647532, 1627701605)
    assert DEV_SEEDS["S2A4"][-1] == 1102836016
    blob = json.dumps(
        {k: {n: list(v) for n, v in t.items()} for k, t in (("official", OFFICIAL_SEEDS), ("dev", DEV_SEEDS))},
        sort_keys=True,
    )
    digest = hashlib.sha256(blob.encode()).hexdigest()
    assert digest == "8df17cfb5233fb55167c44f144084f20ac5dcade9b915eb813cfe4f6a8bd6841"


def test_seeds_for_prefix_and_name_forms():
    full = all_seeds("S2A4-v0", "official")
    assert seeds_for("S2A4-v0", "official", 5) == full[:5]
    assert seeds_for("s2a4", "official", 5) == full[:5]
    assert seeds_for("S2A4-v7", "official", 5) == full[:5]  # a new version keeps the seeds
    assert seeds_for("S2A4-v0", "official") == full
    assert seeds_for("S2A4-v0", "dev", 100) == DEV_SEEDS["S2A4"]
    assert seeds_for("S1A2-v0", "official", 1) != seeds_for("S2A3-v0", "official", 1)


def test_seeds_for_errors():
    with pytest.raises(ValueError, match="has 100 seeds; 101 were asked for"):
        seeds_for("S2A4-v0", "official", 101)
    with pytest.raises(ValueError, match="at least 1"):
        seeds_for("S2A4-v0", "official", 0)
    with pytest.raises(ValueError, match="unknown seed set 'train'"):
        seeds_for("S2A4-v0", "train", 1)


def test_derived_seeds_for_custom_names():
    official, dev = all_seeds("tinyA2-v0", "official"), all_seeds("TINYA2", "dev")
    assert official[:2] == (1549182466, 1908493137)  # stable across runs and machines
    assert dev[:2] == (1114796374, 1583250622)
    assert len(official) == len(dev) == 100
    assert len(set(official) | set(dev)) == 200
    assert not (set(official) | set(dev)) & set(_published())
    assert all(1 <= s < 2**31 for s in official + dev)
    assert all_seeds("otherA3-v0", "official") != official


# --------------------------------------------------------------------------- RNG hygiene
_ALLOWED_NP_RANDOM = {"default_rng", "SeedSequence", "Generator", "PCG64"}
# Saving and restoring the global state draws nothing: train-marl's checkpoints carry sb3's own draws from it (the
# minibatch shuffles), so that a resumed run is the uninterrupted one.
_STATE_ONLY = {"rl/marl.py": {"get_state", "set_state"}}
_NP_RANDOM_CALL = re.compile(r"\b(?:np|numpy)\.random\.(\w+)\s*\(")


def test_package_uses_no_global_rng():
    sources = sorted(PACKAGE.rglob("*.py"))
    assert len(sources) > 5
    problems = []
    for path in sources:
        for lineno, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            code = line.split("#", 1)[0]
            for match in _NP_RANDOM_CALL.finditer(code):
                allowed = _ALLOWED_NP_RANDOM | _STATE_ONLY.get(path.relative_to(PACKAGE).as_posix(), set())
                if match.group(1) not in allowed:
                    problems.append(f"{path.relative_to(PACKAGE)}:{lineno}: np.random.{match.group(1)}(")
            if re.match(r"\s*(import random\b|from random import)", code):
                problems.append(f"{path.relative_to(PACKAGE)}:{lineno}: {code.strip()}")
            if re.match(r"\s*from numpy\.random import", code):
                names = set(re.findall(r"\w+", code.split("import", 1)[1]))
                if names - _ALLOWED_NP_RANDOM:
                    problems.append(f"{path.relative_to(PACKAGE)}:{lineno}: {code.strip()}")
    assert not problems, "global RNG use:\n" + "\n".join(problems)
