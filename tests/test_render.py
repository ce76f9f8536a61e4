"""rgb_array frames, the pygame window and video files."""

import os

import numpy as np
import pytest

from warehouse_marl.core import AmrState, SimConfig, Simulation, TaskSet, parse_map
from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.policies import make_policy
from warehouse_marl.render import AMR_COLOURS, MapCanvas, render_simulation
from warehouse_marl.render.rgb import HOLD_COLOUR, PALLET_COLOUR, PICKUP_COLOUR
from warehouse_marl.render.video import render_replication, simulation_frames, step_boundaries, write_video

CORRIDOR = parse_map("name: c\nsource: t\nnotes: t\n\n###############\n#S...........D#\n###############\n")


def corridor_sim(**traffic):
    """Two AMRs head-on in a corridor: AMR 0 from the west end to the dock, AMR 1 from the east end to the shelf."""
    wmap = CORRIDOR
    s, d = wmap.cell(1, 1), wmap.cell(1, 13)
    tasks = TaskSet(np.array([0, 1], np.int32), np.array([1, 0], np.int8), np.array([d, s], np.int32),
                    np.array([s, d], np.int32), wmap.rc([d, s]), wmap.rc([s, d]))
    return Simulation(wmap, SimConfig(num_amrs=2, num_tasks=2), 0, tasks=tasks, starts=[wmap.cell(1, 2), wmap.cell(1, 12)])


def colour_count(frame, colour):
    return int((frame == np.array(colour, np.uint8)).all(axis=-1).sum())


def test_frame_shape_dtype_and_scale():
    sim = get_scenario("S2A4").simulation(1)
    for scale in (1, 3):
        frame = render_simulation(sim, scale=scale)
        canvas = MapCanvas(sim.map, scale)
        assert frame.dtype == np.uint8 and frame.shape == canvas.shape
        assert frame.shape[:2] == (110 * scale + canvas.bar_height, 110 * scale)
    with pytest.raises(ValueError, match="scale must be an integer in"):
        MapCanvas(sim.map, 0)


def test_same_seed_same_frames():
    a = list(simulation_frames(get_scenario("S1A2").simulation(4), make_policy("std"), scale=2, every=25))
    b = list(simulation_frames(get_scenario("S1A2").simulation(4), make_policy("std"), scale=2, every=25))
    assert len(a) == len(b) > 3
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[0], a[1])  # the AMRs move


def test_step_boundaries_match_a_plain_run():
    sim = get_scenario("S2A3").simulation(9)
    times = list(step_boundaries(sim, make_policy("std")))
    assert times == list(range(times[-1] + 1))
    assert sim.metrics().summary() == get_scenario("S2A3").run(make_policy("std"), 9).summary()


def test_a_hold_is_red_and_a_carried_pallet_shows():
    sim = corridor_sim()
    policy = lambda request: int(request.tasks.ids[0])  # noqa: E731
    frames = {}
    for t in step_boundaries(sim, policy):
        held = sim.held()
        frames[t] = (render_simulation(sim, scale=4), held.copy(), list(sim.state))
    # Head-on meeting: both AMRs held at some boundary, drawn red there and not before.
    held_times = [t for t, (_, held, _) in frames.items() if held.all()]
    assert held_times, "the corridor meeting must hold both AMRs"
    frame, _, _ = frames[held_times[0]]
    assert colour_count(frame, HOLD_COLOUR) > 0
    assert colour_count(frames[0][0], HOLD_COLOUR) == 0
    # A carrying AMR has a pallet; an AMR on its way to a pickup has none.
    carrying = [t for t, (_, held, states) in frames.items() if AmrState.CARRYING in states and not held.any()]
    assert carrying and colour_count(frames[carrying[0]][0], PALLET_COLOUR) > 0
    assert colour_count(frames[0][0], PALLET_COLOUR) == 0
    assert colour_count(frames[0][0], AMR_COLOURS[AmrState.TO_PICKUP]) > 0


@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
def test_video_decodes_with_one_frame_per_step(tmp_path, suffix):
    imageio = pytest.importorskip("imageio.v2")
    scenario = get_scenario("S1A2")
    makespan = scenario.run(make_policy("std"), 2).makespan
    out = tmp_path / f"run{suffix}"
    every = 1 if suffix == ".mp4" else 10
    count = render_replication(scenario, make_policy("std"), 2, out, scale=2, every=every, progress=False)
    expected = makespan + 1 if every == 1 else len(range(0, makespan + 1, every)) + (makespan % every != 0)
    assert count == expected
    if suffix == ".mp4":
        decoded = sum(1 for _ in imageio.get_reader(out))
    else:
        decoded = len(imageio.mimread(out, memtest=False))
    assert decoded == expected
    assert not list(tmp_path.glob(".*partial*"))


def test_write_video_rejects_bad_paths(tmp_path):
    with pytest.raises(ValueError, match="must end in .mp4 or .gif"):
        write_video([], tmp_path / "x.avi")


def test_human_viewer_headless(monkeypatch):
    pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    from warehouse_marl.render.viewer import Viewer

    viewer = Viewer(fps=1000)
    frame = render_simulation(get_scenario("S2A4").simulation(0), scale=2)
    viewer.show(frame)
    viewer.show(frame)
    assert viewer._screen.get_size() == (frame.shape[1], frame.shape[0])
    viewer.close()
    assert viewer.closed


def test_rendering_does_not_import_pygame_or_imageio():
    import subprocess
    import sys

    code = (
        "import sys; from warehouse_marl.core.scenarios import get_scenario; from warehouse_marl.render import render_simulation;"
        "render_simulation(get_scenario('S2A4').simulation(0));"
        "print('pygame' in sys.modules, 'imageio' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=dict(os.environ))
    assert out.stdout.split() == ["False", "False"]


def test_render_command(tmp_path, capsys):
    from warehouse_marl.cli import main

    out = tmp_path / "run.gif"
    assert main(["render", "--scenario", "S1A2", "--seed", "1", "--out", str(out), "--scale", "1", "--every", "20",
                 "--no-progress"]) == 0
    assert out.is_file() and "frames of S1A2-v0 under 'std', seed 1" in capsys.readouterr().out
    for argv, message in (
        (["--out", str(tmp_path / "x.avi")], "--out must end in .mp4 or .gif"),
        (["--out", str(tmp_path / "nowhere" / "x.gif")], "does not exist"),
        (["--out", str(out), "--policy", "std,random"], "--policy must name one policy"),
        (["--out", str(out), "--scenario", "all"], "--scenario must name one scenario"),
        (["--out", str(out), "--scenario", "S9"], "unknown scenario 'S9'"),
    ):
        assert main(["render", *argv]) == 2
        assert message in capsys.readouterr().err


def test_render_command_on_a_lifelong_scenario(tmp_path, capsys):
    from PIL import Image

    from warehouse_marl.cli import main

    out = tmp_path / "lifelong.gif"
    assert main(["render", "--scenario", "S2A8-P85B", "--seed", "0", "--out", str(out), "--scale", "1", "--every",
                 "1000", "--no-progress"]) == 0
    assert "frames of S2A8-P85B-v0 under 'std', seed 0" in capsys.readouterr().out
    with Image.open(out) as gif:
        assert gif.n_frames >= 4  # one frame every 1,000 steps of the 5,000-step horizon


def test_aec_env_frames_and_human_mode(monkeypatch):
    import warehouse_marl

    env = warehouse_marl.env(scenario="S1A2", render_mode="rgb_array", render_scale=2)
    env.reset(seed=3)
    first = env.render()
    assert first.dtype == np.uint8 and first.shape == MapCanvas(get_scenario("S1A2").load_map(), 2).shape
    for agent in env.agent_iter(6):
        _, _, term, trunc, _ = env.last()
        env.step(None if term or trunc else int(np.flatnonzero(env.observe(agent)["action_mask"])[0]))
    assert not np.array_equal(env.render(), first)
    pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    human = warehouse_marl.env(scenario="S1A2", render_mode="human", render_scale=1)
    human.reset(seed=0)
    assert human.render() is None
    human.close()


def test_record_video_wrappers(tmp_path):
    pytest.importorskip("moviepy")
    import gymnasium
    from gymnasium.wrappers import RecordVideo
    from pettingzoo.utils.wrappers import RecordVideo as AecRecordVideo

    import warehouse_marl

    gym_env = RecordVideo(gymnasium.make("warehouse_marl/Dispatch-S2A3-v0", render_mode="rgb_array", render_scale=1),
                          str(tmp_path / "gym"), episode_trigger=lambda episode: True)
    gym_env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = gym_env.step(gym_env.unwrapped.expert_action())
        done = term or trunc
    gym_env.close()
    assert list((tmp_path / "gym").glob("*.mp4"))

    aec = AecRecordVideo(warehouse_marl.raw_env(scenario="S1A2", render_mode="rgb_array", render_scale=1),
                         str(tmp_path / "aec"), episode_trigger=lambda episode: True)
    aec.reset(seed=0)
    for agent in aec.agent_iter():
        _, _, term, trunc, _ = aec.last()
        aec.step(None if term or trunc else int(np.flatnonzero(aec.observe(agent)["action_mask"])[0]))
    aec.close()
    assert list((tmp_path / "aec").glob("*.mp4"))


def lifelong_with_breakdowns(horizon=300):
    """S2 with 4 AMRs, Poisson arrivals and frequent breakdowns (unpicked tasks released), a short horizon."""
    from warehouse_marl.core.config import Disruption, TaskStream
    from warehouse_marl.core.scenarios import custom_scenario, maps_dir

    return custom_scenario(maps_dir() / "S2.txt", 4, "S2A4-LLB-v0", stream=TaskStream("poisson", rate=0.047),
                           horizon=horizon, warmup=50, max_visible=8, breakdowns=Disruption(0.004, 15, 50),
                           on_breakdown="release")


def cell_pixel(frame, wmap, cell, scale):
    """The pixel at the centre of a map cell."""
    row, col = divmod(int(cell), wmap.shape[1])
    return tuple(int(v) for v in frame[row * scale + scale // 2, col * scale + scale // 2])


def test_a_lifelong_frame_shows_a_broken_amr_and_the_waiting_tasks(tmp_path):
    imageio = pytest.importorskip("imageio.v2")
    scenario = lifelong_with_breakdowns()
    sim, scale = scenario.simulation(1), 4
    shot = None
    for t in step_boundaries(sim, make_policy("std")):
        broken = [i for i, s in enumerate(sim.state) if s == AmrState.BROKEN]
        if broken and len(sim.unassigned()):
            shot = (t, broken, sim.cells.copy(), sim.unassigned(), render_simulation(sim, scale=scale))
            break
    assert shot is not None, "an AMR breaks down while tasks wait (0.4 % per AMR-step)"
    t, broken, cells, waiting, frame = shot
    png = tmp_path / "frame.png"
    imageio.imwrite(png, frame)
    image = imageio.imread(png)  # the picture as a viewer opens it
    for i in broken:
        assert cell_pixel(image, sim.map, cells[i], scale) == AMR_COLOURS[AmrState.BROKEN]
    others = [i for i in range(len(cells)) if i not in broken]
    assert all(cell_pixel(image, sim.map, cells[i], scale) != AMR_COLOURS[AmrState.BROKEN] for i in others)
    near_amr = {int(sim.map.cell(r + dr, c + dc)) for r, c in sim.map.rc(cells) for dr in (-1, 0, 1)
                for dc in (-1, 0, 1)}  # an AMR's 3 x 3 ft square covers what is under it
    shown = [cell_pixel(image, sim.map, c, scale) == PICKUP_COLOUR
             for c in sim.tasks.pickup_cells[waiting] if int(c) not in near_amr]
    assert shown and all(shown)  # every waiting task's pickup is a dark green dot
    # The same frame inside a GIF of the replication: the broken AMR's cell is still the BROKEN colour.
    out = tmp_path / "run.gif"
    count = render_replication(scenario, make_policy("std"), 1, out, scale=scale, every=t, progress=False)
    frames = imageio.mimread(out, memtest=False)
    horizon, start = scenario.config.horizon, scenario.simulation(1).time  # the first arrival's request
    times = [u for u in range(start, horizon + 1) if u % t == 0 or u == horizon]
    assert count == len(frames) == len(times) and start > 0
    gif = np.asarray(frames[times.index(t)])[..., :3]
    for i in broken:
        assert np.abs(np.array(cell_pixel(gif, sim.map, cells[i], scale)) - AMR_COLOURS[AmrState.BROKEN]).max() <= 8
