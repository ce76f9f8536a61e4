"""Where the shipped models live: ``baselines/<kind>`` inside the installed package, or in the checkout."""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent.parent


def shipped_models_dir(kind: str) -> Path:
    """The folder of one kind of shipped model (``"paper_dqn"``, ``"distilled"``).

    Args:
        kind: The folder's name under ``baselines/``.

    Returns:
        ``warehouse_marl/baselines/<kind>`` in an installed wheel, else the checkout's ``baselines/<kind>``.
    """
    packaged = _PACKAGE / "baselines" / kind
    if packaged.is_dir():
        return packaged
    return _PACKAGE.parent / "baselines" / kind


__all__ = ["shipped_models_dir"]
