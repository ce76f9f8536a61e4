"""Replay GIFs of an entry: the choices its sandboxed policy made on one seed, replayed into the renderer.

The policy file runs once in the harness's sandbox (:func:`warehouse_marl.evaluation.replay.record_replication`),
which returns the choices it made; replaying them in-process (``ReplayPolicy``) gives the same replication, drawn
frame by frame by :mod:`warehouse_marl.render`. So the site never imports a submitted file into its own process.
A GIF is cached (:mod:`.cache`) by the policy's and weights' sha256, the scenario, seed, steps and the package
version; an entry whose policy file is not committed gets no replay.
"""

from __future__ import annotations

import io
import itertools
from pathlib import Path

import numpy as np

from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.evaluation.limits import Limits
from warehouse_marl.evaluation.replay import ReplayPolicy, record_replication
from warehouse_marl.evaluation.site.cache import cache_key, cached

REPLAY_SCENARIOS = {"paper": "S2A4-v0", "lifelong": "S2A4-P85-v0"}
"""The scenario of each track whose first official seed an entry's replay shows."""

REPLAY_STEPS = {"paper": None, "lifelong": 300}
"""Time steps a replay shows from the first dispatch request: all of a batch, the first 300 of a lifelong one."""

SCALE = 3
"""Pixels per 1 ft cell in a replay."""

EVERY = 2
"""Time steps per frame of a replay."""

FPS = 15.0
"""Frames per second of a replay."""

_RENDER_VERSION = 1  # part of the cache key: bump when the frames' look changes


def replay_target(track: str) -> tuple[str, int, int | None]:
    """``(scenario id, seed, steps)`` of a track's replays: the first official seed of its replay scenario."""
    sid = REPLAY_SCENARIOS[track]
    return sid, int(seeds_for(sid, "official", 1)[0]), REPLAY_STEPS[track]


def _frames(scenario, seed: int, choices, steps: int | None):
    """RGB frames of the replication replayed from ``choices``: every :data:`EVERY` steps, at most ``steps``."""
    from warehouse_marl.render.rgb import MapCanvas, render_simulation
    from warehouse_marl.render.video import step_boundaries

    sim = scenario.simulation(seed)
    canvas = MapCanvas(sim.map, SCALE)
    start = None
    for t in step_boundaries(sim, ReplayPolicy(choices)):
        start = t if start is None else start
        last = sim.done or (steps is not None and t - start >= steps)
        if (t - start) % EVERY == 0 or last:
            yield render_simulation(sim, canvas)
        if last:
            return


def gif_bytes(frames, fps: float = FPS) -> bytes:
    """Frames (``(H, W, 3) uint8`` each) as an endlessly looping GIF, written with Pillow."""
    from PIL import Image

    frames = iter(frames)
    first = next(frames)
    palette = Image.fromarray(first).quantize(colors=64, method=Image.Quantize.MEDIANCUT)
    images = [Image.fromarray(np.ascontiguousarray(f)).quantize(palette=palette, dither=Image.Dither.NONE)
              for f in itertools.chain([first], frames)]
    buffer = io.BytesIO()
    images[0].save(buffer, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0,
                   optimize=False)
    return buffer.getvalue()


def replay_gif(entry: dict, track: str, policy_file: Path, weights_file: Path | None,
               cache_dir: Path | None) -> bytes:
    """An entry's replay GIF on its track's replay seed (:func:`replay_target`), from the cache when there.

    Args:
        entry: The entry (its ``policy_sha256`` and ``weights_sha256`` key the cache).
        track: ``"paper"`` or ``"lifelong"``.
        policy_file: The committed policy file (its sha256 is the entry's).
        weights_file: Its weights file, or ``None``.
        cache_dir: The replay cache folder, or ``None`` for none.

    Raises:
        SubmissionRejected: The policy failed when recorded.
    """
    sid, seed, steps = replay_target(track)
    key = cache_key("replay", _RENDER_VERSION, SCALE, EVERY, FPS, entry["policy_sha256"], entry["weights_sha256"],
                    sid, seed, steps)

    def make() -> bytes:
        scenario = get_scenario(sid)
        lim = entry["limits"]  # the limits the entry was scored under
        limits = Limits(lim["decision_s"], lim["setup_s"], lim["total_s"])
        choices = record_replication(policy_file, scenario, seed, weights_path=weights_file, limits=limits)
        return gif_bytes(_frames(scenario, seed, choices, steps))

    return cached(cache_dir, f"{key}.gif", make)


__all__ = ["EVERY", "FPS", "REPLAY_SCENARIOS", "REPLAY_STEPS", "SCALE", "gif_bytes", "replay_gif", "replay_target"]
