"""The wheel ships the maps and each shipped model's weights and config, nothing large besides; CITATION.cff.

The wheel is built once per module (``pip wheel``, a few seconds). The
paper-dqn test runs the policy from the unpacked wheel, in a fresh process
whose ``warehouse_marl`` is the wheel's copy, and compares one replication with
the committed leaderboard entry.
"""

import importlib.util
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "baselines" / "paper_dqn"
SHIPPED_MODEL_FILES = {"model.pt", "config.json"}
LARGE_BYTES = 512 * 1024  # anything in the wheel above this (uncompressed) must be a model's weights


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel built from this checkout."""
    out = tmp_path_factory.mktemp("wheel")
    result = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q", "-w", str(out)],
        capture_output=True, text=True,
    )
    if result.returncode != 0:
        pytest.fail(f"pip wheel failed:\n{result.stderr[-2000:]}")
    (path,) = out.glob("warehouse_marl-*.whl")
    return path


@pytest.mark.slow
def test_wheel_contains_maps_and_package(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for name in ("warehouse_marl/maps/S1.txt", "warehouse_marl/maps/S2.txt", "warehouse_marl/core/sim.py"):
        assert name in names
    for path in ("S1.txt", "S2.txt"):
        assert zipfile.ZipFile(wheel).read(f"warehouse_marl/maps/{path}") == (ROOT / "maps" / path).read_bytes()


@pytest.mark.slow
def test_wheel_ships_each_model_and_nothing_else_of_baselines(wheel):
    archive = zipfile.ZipFile(wheel)
    shipped = [n for n in archive.namelist() if n.startswith("warehouse_marl/baselines/")]
    # The distilled dispatcher's one model: its two files, byte for byte (no logs, plot or held-out map).
    distilled = [f"warehouse_marl/baselines/distilled/{file}" for file in SHIPPED_MODEL_FILES]
    assert sorted(n for n in shipped if n.startswith("warehouse_marl/baselines/distilled/")) == sorted(distilled)
    for name in distilled:
        assert archive.read(name) == (ROOT / name.replace("warehouse_marl/", "", 1)).read_bytes()
    shipped = [n for n in shipped if n not in distilled]
    # ippo's and mappo's models, one per track, with the recipe train-marl reads (no curves, card or figure)
    marl = [f"warehouse_marl/baselines/{a}/{t}/{f}" for a in ("ippo", "mappo") for t in ("paper", "lifelong")
            for f in (*SHIPPED_MODEL_FILES, "recipe.json")]
    assert sorted(n for n in shipped if n.split("/")[2] in ("ippo", "mappo")) == sorted(marl)
    for name in marl:
        assert archive.read(name) == (ROOT / name.replace("warehouse_marl/", "", 1)).read_bytes()
    shipped = [n for n in shipped if n not in marl]
    # Only paper_dqn/<map>/model.pt and config.json: no logs, figures or earlier training stages.
    for name in shipped:
        parts = name.split("/")
        assert len(parts) == 5 and parts[2] == "paper_dqn" and parts[4] in SHIPPED_MODEL_FILES, name
    # Every model folder of the checkout is shipped, both files byte for byte.
    folders = sorted(p.parent for p in MODELS.glob("*/model.pt"))
    assert [f.name for f in folders] == ["S1", "S2"]
    for folder in folders:
        for file in SHIPPED_MODEL_FILES:
            assert archive.read(f"warehouse_marl/baselines/paper_dqn/{folder.name}/{file}") == (folder / file).read_bytes()
    assert len(shipped) == 2 * len(folders)
    # Nothing else large: the weights are the only files above LARGE_BYTES.
    large = [i.filename for i in archive.infolist() if i.file_size > LARGE_BYTES]
    assert sorted(large) == sorted([f"warehouse_marl/baselines/paper_dqn/{f.name}/model.pt" for f in folders]
                                   + [n for n in distilled + marl if n.endswith("model.pt")
                                      and archive.getinfo(n).file_size > LARGE_BYTES])


@pytest.mark.slow
@pytest.mark.skipif(importlib.util.find_spec("torch") is None, reason="needs the rl extra (torch)")
def test_paper_dqn_runs_from_the_unpacked_wheel(wheel, tmp_path):
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    entry = json.loads((ROOT / "leaderboard" / "entries" / "paper-dqn.json").read_text())
    expected = entry["scenarios"]["S1A2-v0"]["per_replication"][0]
    code = (
        "import json, sys\n"
        "import warehouse_marl\n"
        "from warehouse_marl import get_scenario, make_policy\n"
        "from warehouse_marl.policies.paper_dqn import models_dir\n"
        "metrics = get_scenario('S1A2').run(make_policy('paper-dqn'), seed=int(sys.argv[1])).summary()\n"
        "print(json.dumps({'package': warehouse_marl.__file__, 'models': str(models_dir()), 'metrics': metrics}))\n"
    )
    env = {**os.environ, "PYTHONPATH": str(site)}
    result = subprocess.run([sys.executable, "-c", code, str(expected["seed"])], capture_output=True, text=True,
                            cwd=tmp_path, env=env)
    assert result.returncode == 0, result.stderr[-2000:]
    out = json.loads(result.stdout.strip().splitlines()[-1])
    assert Path(out["package"]).is_relative_to(site)  # the wheel's copy, not the checkout's
    assert Path(out["models"]) == site / "warehouse_marl" / "baselines" / "paper_dqn"
    assert out["metrics"] == {k: expected[k] for k in ("traffic", "distance", "makespan", "mft")}


def test_citation_cff():
    text = (ROOT / "CITATION.cff").read_text()
    assert "cff-version: 1.2.0" in text
    assert "references:" in text
    assert "Task selection by autonomous mobile robots in a warehouse using deep reinforcement learning" in text
    assert "Winter Simulation Conference" in text
    for author in ("Li", "Sankaran", "Kuhl", "Ganguly", "Kwasinski", "Ptucha"):
        assert f"family-names: {author}" in text
