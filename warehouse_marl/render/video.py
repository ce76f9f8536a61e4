"""Videos of a replication: frames step by step, written to MP4 or GIF.

``imageio`` (with ``imageio-ffmpeg`` for MP4) is imported only when a file is
written; install them with ``pip install "warehouse-marl[render]"``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

import numpy as np

from warehouse_marl.render.rgb import MapCanvas, render_simulation

VIDEO_SUFFIXES = (".mp4", ".gif")


def step_boundaries(sim, policy) -> Iterator[int]:
    """Run ``sim`` under ``policy`` one time step at a time, yielding each boundary time.

    At each yield every dispatch request of that boundary has been served, so
    the simulation shows the state at time ``t``. Ends after the boundary at
    which the replication finishes. ``policy.reset`` is called first, as
    :meth:`~warehouse_marl.core.Simulation.run` does.
    """
    reset = getattr(policy, "reset", None)
    if callable(reset):
        reset(np.random.default_rng(sim.policy_seed))
    t = sim.time
    sim.advance(until=t)
    while True:
        while sim.request is not None:
            sim.dispatch(policy(sim.request), until=t)
        yield t
        if sim.done:
            return
        t += 1
        sim.advance(until=t)


def simulation_frames(sim, policy, scale: int = 4, every: int = 1) -> Iterator[np.ndarray]:
    """RGB frames of a replication, one per ``every`` time steps (and always the last).

    Args:
        sim: A fresh :class:`~warehouse_marl.core.Simulation`.
        policy: The dispatch policy.
        scale: Pixels per cell.
        every: Time steps between frames (>= 1).
    """
    if every < 1:
        raise ValueError(f"every must be >= 1, got {every}")
    canvas = MapCanvas(sim.map, scale)
    for t in step_boundaries(sim, policy):
        if t % every == 0 or sim.done:
            yield render_simulation(sim, canvas)


def write_video(frames, path: str | Path, fps: float = 10.0, total: int | None = None, progress: bool = True) -> int:
    """Write RGB frames to ``path`` (``.mp4`` or ``.gif``); return the number of frames.

    The file is written under a temporary name and renamed when complete, so an
    interrupted run leaves no half-written video.

    Args:
        frames: An iterable of ``(H, W, 3) uint8`` frames of one size.
        path: The output file; its suffix picks the format.
        fps: Frames per second of the video.
        total: Expected frame count, for the progress bar.
        progress: Show a progress bar on stderr.

    Raises:
        ValueError: Unsupported suffix or bad ``fps``.
        ImportError: imageio (or imageio-ffmpeg for MP4) is not installed.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"video path must end in {' or '.join(VIDEO_SUFFIXES)}, got {str(path)!r}")
    if not fps > 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    try:
        import imageio.v2 as imageio
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ImportError('writing videos needs imageio: pip install "warehouse-marl[render]"') from exc
    from tqdm import tqdm

    tmp = path.with_name(f".{path.stem}.partial{suffix}")
    if suffix == ".mp4":
        writer = imageio.get_writer(tmp, format="FFMPEG", fps=fps, codec="libx264", macro_block_size=2,
                                    pixelformat="yuv420p", ffmpeg_log_level="error")
    else:
        writer = imageio.get_writer(tmp, format="GIF", mode="I", duration=1000.0 / fps, loop=0)
    count = 0
    try:
        with writer, tqdm(total=total, unit="frame", desc=path.name, disable=not progress) as bar:
            for frame in frames:
                writer.append_data(frame)
                count += 1
                bar.update(1)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return count


def render_replication(scenario, policy, seed: int, out: str | Path, scale: int = 4, fps: float = 10.0,
                       every: int = 1, progress: bool = True) -> int:
    """Write a video of one replication of ``scenario`` under ``policy``; return its frame count.

    The replication runs once without frames first (milliseconds) to learn its
    length for the progress bar; ``policy.reset`` makes the second run identical.
    The video starts at the replication's first dispatch request: t = 0 for a
    batch, the first arrival for a lifelong replication (a lifelong one ends at
    its horizon).
    """
    end = scenario.run(policy, seed).makespan  # the last boundary (a lifelong replication's: its end)
    sim = scenario.simulation(seed)
    start = sim.time
    total = len(range(-(-start // every) * every, end + 1, every)) + (end % every != 0)
    frames = simulation_frames(sim, policy, scale, every)
    return write_video(frames, out, fps=fps, total=total, progress=progress)
