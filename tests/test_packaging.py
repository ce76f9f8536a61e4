"""The wheel ships the maps, and CITATION.cff names the software and the paper."""

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_wheel_contains_maps_and_package(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-q", "-w", str(tmp_path)],
        capture_output=True, text=True,
    )
    if result.returncode != 0:
        pytest.fail(f"pip wheel failed:\n{result.stderr[-2000:]}")
    (wheel,) = tmp_path.glob("warehouse_marl-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for name in ("warehouse_marl/maps/S1.txt", "warehouse_marl/maps/S2.txt", "warehouse_marl/core/sim.py"):
        assert name in names
    for path in ("S1.txt", "S2.txt"):
        assert zipfile.ZipFile(wheel).read(f"warehouse_marl/maps/{path}") == (ROOT / "maps" / path).read_bytes()


def test_citation_cff():
    text = (ROOT / "CITATION.cff").read_text()
    assert "cff-version: 1.2.0" in text
    assert "references:" in text
    assert "Task selection by autonomous mobile robots in a warehouse using deep reinforcement learning" in text
    assert "Winter Simulation Conference" in text
    for author in ("Li", "Sankaran", "Kuhl", "Ganguly", "Kwasinski", "Ptucha"):
        assert f"family-names: {author}" in text
