"""Rendering: pure-numpy RGB frames (``rgb``), a pygame window (``viewer``, imported lazily), video files (``video``)."""

from warehouse_marl.render.rgb import AMR_COLOURS, MapCanvas, render_simulation

__all__ = ["AMR_COLOURS", "MapCanvas", "render_simulation"]
