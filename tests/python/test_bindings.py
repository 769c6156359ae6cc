"""The Python bindings (crates/surge-py, module `surge`), built and installed into the test
environment by scripts/python-tests.

Scenes run on the CPU backend, except one GPU smoke test where `surge info` lists an adapter
(lavapipe in CI). Byte identity with the command line is checked against the surge binary named
by SURGE_BIN, baking the same scene on the same backend.
"""

import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from plyfile import PlyData

import surge

ROOT = Path(__file__).resolve().parents[2]
STILL = ROOT / "tests" / "data" / "still_water.toml"
BINARY = os.environ.get("SURGE_BIN", str(ROOT / "target" / "release" / "surge"))


def run_cli(*args):
    """Runs the surge binary, failing the test with its output when it fails."""
    result = subprocess.run(
        [BINARY, *map(str, args)], cwd=ROOT, capture_output=True, text=True
    )
    assert result.returncode == 0, f"surge {args}: {result.returncode}\n{result.stderr}"
    return result


def test_still_water_stays_still():
    sim = surge.Simulation(surge.Scene.load(STILL), backend="cpu")
    n = sim.particle_count
    assert n == 12 * 6 * 3 * 8
    worst = 0.0
    for frame in range(1, 6):
        stats = sim.advance_frame()
        assert stats["frame"] == frame == sim.frame
        assert stats["particles"] == n
        worst = max(worst, stats["max_speed"])
    assert sim.time == pytest.approx(5 / 30)
    speeds = np.linalg.norm(sim.velocities, axis=1)
    # crates/surge-cpu/tests/physics.rs holds the finer tank below 1e-5 m/s for a second.
    assert worst < 1e-4 and speeds.max() < 1e-4, (worst, speeds.max())


def test_arrays_and_stats_keys(tmp_path):
    sim = surge.Simulation(surge.Scene.load(STILL), backend="cpu", threads=1)
    x, v = sim.positions, sim.velocities
    assert x.shape == v.shape == (sim.particle_count, 3)
    assert x.dtype == v.dtype == np.float32
    assert sim.frame == 0 and sim.time == 0.0 and sim.backend == "cpu"
    stats = sim.advance_frame()
    # The keys, in order, and the values but the measured times, of stats.jsonl's row.
    run_cli("run", STILL, "--backend", "cpu", "--frames", 1, "--out", tmp_path, "--quiet")
    rows = (tmp_path / "stats.jsonl").read_text().splitlines()
    row = json.loads(rows[1])
    assert list(stats) == list(row)
    assert list(stats["pass_ms"]) == list(row["pass_ms"])
    assert {k: v for k, v in stats.items() if k not in ("wall_ms", "pass_ms")} == {
        k: v for k, v in row.items() if k not in ("wall_ms", "pass_ms")
    }


def test_two_runs_are_equal():
    def run():
        sim = surge.Simulation(surge.Scene.load(STILL), backend="cpu")
        for _ in range(3):
            sim.advance_frame()
        return sim.positions, sim.velocities

    (x1, v1), (x2, v2) = run(), run()
    assert np.array_equal(x1, x2) and np.array_equal(v1, v2)


@pytest.mark.parametrize("backend", ["cpu", "gpu"])
def test_step_advances_time(backend):
    """step(dt) moves the clock by dt and not the frame index; the next frame ends on 1/fps; still
    water stays still through both; the backends give the same figures' keys."""
    if backend == "gpu" and "adapter 0" not in run_cli("info").stdout:
        pytest.fail("no GPU adapter: the test command installs lavapipe")
    sim = surge.Simulation(surge.Scene.load(STILL), backend=backend)
    s = sim.step(1e-3)
    assert s["dt"] == 1e-3 and not s["pressure_unconverged"]
    assert (s["divergence_before"] is None) == (backend == "gpu")
    assert sim.time == pytest.approx(1e-3) and sim.frame == 0
    with pytest.raises(ValueError):
        sim.step(-1.0)
    stats = sim.advance_frame()
    assert stats["frame"] == 1 and sim.frame == 1
    assert sim.time == stats["time"] == pytest.approx(1 / surge.Scene.load(STILL).fps)
    assert np.linalg.norm(sim.velocities, axis=1).max() < 1e-5


def test_bake_matches_the_command_line(tmp_path):
    cli, py = tmp_path / "cli", tmp_path / "py"
    run_cli("run", STILL, "--backend", "cpu", "--frames", 3, "--checkpoint-every", 2,
            "--mesh", "--out", cli, "--quiet")
    sim = surge.Simulation(surge.Scene.load(STILL), backend="cpu")
    summary = sim.bake(py, frames=3, checkpoint_every=2, mesh=True, progress=False)
    assert summary["substeps"] > 0
    assert sim.frame == 3
    names = sorted(p.name for p in cli.iterdir())
    assert names == sorted(p.name for p in py.iterdir())
    assert "frame_000003.ply" in names and "checkpoint_000002.surge" in names
    assert "mesh_000003.obj" in names
    for name in names:
        if name == "stats.jsonl":
            continue
        assert (cli / name).read_bytes() == (py / name).read_bytes(), name
    # stats.jsonl differs only in the measured times.
    a, b = surge.read_stats(cli), surge.read_stats(py)
    assert len(a) == len(b) == 4
    for ra, rb in zip(a, b):
        assert list(ra) == list(rb)
        for key in ra:
            if key not in ("wall_ms", "pass_ms"):
                assert ra[key] == rb[key], key
    # The last frame read back, with Surge's reader and independently.
    x, v = surge.read_frame(py / "frame_000003.ply")
    assert np.array_equal(x, sim.positions) and np.array_equal(v, sim.velocities)
    vertex = PlyData.read(str(py / "frame_000003.ply"))["vertex"]
    assert np.array_equal(x[:, 0], vertex["x"]) and np.array_equal(v[:, 2], vertex["vz"])


def test_bake_continues_from_the_current_frame(tmp_path):
    sim = surge.Simulation(surge.Scene.load(STILL), backend="cpu")
    sim.advance_frame()
    sim.bake(tmp_path, frames=2, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frame_000002.ply", "stats.jsonl"]
    assert [r["frame"] for r in surge.read_stats(tmp_path)] == [2]


def test_malformed_scene_raises_scene_error(tmp_path):
    text = STILL.read_text().replace("cell_size = 0.01", 'cell_size = "fine"')
    line = next(i for i, l in enumerate(text.splitlines(), 1) if "cell_size" in l)
    with pytest.raises(surge.SceneError) as info:
        surge.Scene.from_toml(text)
    assert isinstance(info.value, ValueError)
    assert str(info.value).startswith(f"<scene>:{line}:")
    assert "domain.cell_size" in str(info.value)
    # From a file: exactly what `surge check` prints.
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(surge.SceneError) as info:
        surge.Scene.load(path)
    check = subprocess.run([BINARY, "check", path], capture_output=True, text=True)
    assert check.returncode == 2
    assert str(info.value) == check.stderr.rstrip("\n")
    assert str(info.value).startswith(f"{path}:{line}:")


def test_every_problem_is_reported():
    text = STILL.read_text().replace("fps = 30", "fps = -1").replace(
        "cell_size = 0.01", "cell_size = 0.0"
    )
    with pytest.raises(surge.SceneError) as info:
        surge.Scene.from_toml(text)
    lines = str(info.value).splitlines()
    assert len(lines) >= 2, lines
    assert any("time.fps" in l for l in lines) and any("domain.cell_size" in l for l in lines)


def test_wrong_backend_raises_value_error():
    scene = surge.Scene.load(STILL)
    with pytest.raises(ValueError, match="backend"):
        surge.Simulation(scene, backend="tpu")
    with pytest.raises(ValueError):
        surge.Simulation(scene, backend="cpu", threads=0)


def has_adapter():
    info = subprocess.run([BINARY, "info"], capture_output=True, text=True)
    return info.returncode == 0 and "adapter 0" in info.stdout


@pytest.mark.skipif(not has_adapter(), reason="no GPU adapter (surge info)")
def test_gpu_smoke():
    sim = surge.Simulation(surge.Scene.load(STILL), backend="gpu")
    assert sim.backend == "gpu"
    n = sim.particle_count
    stats = sim.advance_frame()
    assert stats["frame"] == 1 == sim.frame and stats["particles"] == n
    assert sim.positions.shape == (n, 3) and sim.positions.dtype == np.float32
    assert stats["max_speed"] < 1e-3


def test_ctrl_c_stops_a_bake_between_frames(tmp_path):
    sim = surge.Simulation(surge.Scene.load(STILL), backend="cpu")
    # The GIL is released while simulating, so this thread runs during the bake.
    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            sim.bake(tmp_path, frames=100_000, progress=False)
    finally:
        timer.cancel()
    frames = sorted(tmp_path.glob("frame_*.ply"))
    assert 1 < len(frames) < 100_000
    # Every frame handed to the writer is complete, with its stats row.
    rows = surge.read_stats(tmp_path)
    assert [r["frame"] for r in rows] == list(range(len(frames)))
    assert sim.frame == len(frames) - 1
    x, _ = surge.read_frame(frames[-1])
    assert x.shape == (sim.particle_count, 3)
    assert not list(tmp_path.glob(".*.tmp"))


def test_ctrl_c_stops_a_long_frame_between_substeps(tmp_path):
    """Still water at 0.5 fps: one frame is some 4000 substeps (about 1.5 s here). Ctrl-C half a
    second into frame 1 stops the bake within a few substeps, not at the frame's end: the
    KeyboardInterrupt names the frame and the substep, frame 0 is on disk and frame 1 is not, the
    simulation stays at the substep reached (frame 0, 0 < time < 2 s), and advance_frame then
    finishes frame 1 exactly at 2 s."""
    text = STILL.read_text().replace("fps = 30", "fps = 0.5")
    sim = surge.Simulation(surge.Scene.from_toml(text), backend="cpu")
    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    started = time.monotonic()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt, match=r"in frame 1 after \d+ of its \d+ substeps"):
            sim.bake(tmp_path, frames=3, progress=False)
    finally:
        timer.cancel()
    stopped = time.monotonic() - started
    assert sorted(p.name for p in tmp_path.glob("frame_*.ply")) == ["frame_000000.ply"]
    assert [r["frame"] for r in surge.read_stats(tmp_path)] == [0]
    assert sim.frame == 0 and 0.0 < sim.time < 2.0, (sim.frame, sim.time)
    # The frame would have taken a while longer: the stop came between substeps.
    rest = time.monotonic()
    stats = sim.advance_frame()
    rest = time.monotonic() - rest
    assert stats["frame"] == 1 and sim.time == 2.0
    assert stopped < 0.5 + 0.8 * (stopped - 0.5 + rest), (stopped, rest)
    assert np.linalg.norm(sim.velocities, axis=1).max() < 1e-4


PLUNGER = ROOT / "tests" / "data" / "plunger.toml"


@pytest.mark.parametrize("backend", ["cpu", "gpu"])
def test_an_obstacle_moved_from_python_pushes_the_liquid(backend):
    """The sphere of plunger.toml, lowered 1 cm a frame from above the water to half under it:
    the liquid moves (the pool stays still when the sphere is left alone), no particle ends
    inside the sphere, and the solid's motion enters the frame (its speed of 0.3 m/s bounds the
    step). On the GPU when `surge info` lists an adapter (CI has lavapipe)."""
    if backend == "gpu" and "adapter 0" not in run_cli("info").stdout:
        pytest.fail("no GPU adapter: the test command installs lavapipe")
    scene = surge.Scene.load(PLUNGER)
    still = surge.Simulation(scene, backend=backend)
    pushed = surge.Simulation(scene, backend=backend)
    with pytest.raises(IndexError):
        pushed.set_obstacle_pose(1, (0.06, 0.05, 0.03))
    with pytest.raises(ValueError):
        pushed.set_obstacle_pose(0, (0.06, float("nan"), 0.03))
    radius, centre = 0.015, np.array([0.06, 0.10, 0.03])
    for frame in range(1, 5):
        centre[1] -= 0.01
        pushed.set_obstacle_pose(0, tuple(centre))
        s = pushed.advance_frame()
        assert s["particles_in_solid"] == 0, s
        still.advance_frame()
    # Two more frames with the sphere held where it ended.
    for _ in range(2):
        assert pushed.advance_frame()["particles_in_solid"] == 0
        still.advance_frame()
    calm = np.linalg.norm(still.velocities, axis=1).max()
    moved = np.linalg.norm(pushed.velocities, axis=1).max()
    assert calm < 1e-3, calm
    assert moved > 0.05, moved
    # Particles are pushed out of the solid (the constraint keeps them a margin outside).
    gap = np.linalg.norm(pushed.positions - centre, axis=1).min()
    assert gap > 0.9 * radius, gap
    # The displaced water rose: the surface away from the sphere is higher than the still pool's.
    far = lambda p: np.abs(p[:, 0] - 0.06) > 0.035
    assert pushed.positions[far(pushed.positions), 1].max() > still.positions[far(still.positions), 1].max()


@pytest.mark.parametrize("backend", ["cpu", "gpu"])
def test_particles_added_from_python_fall_into_the_pool(backend):
    """A 2 cm block of particles (8 a cell) added above the still pool of plunger.toml: the count
    grows by exactly the block, the block's particles come last as given, it falls and joins the
    pool (no particle lost or left above the water after a few frames), and two runs give the
    same arrays. Wrong shapes, NaNs and an overfull declared capacity raise ValueError and change
    nothing."""
    if backend == "gpu" and "adapter 0" not in run_cli("info").stdout:
        pytest.fail("no GPU adapter: the test command installs lavapipe")
    scene = surge.Scene.load(PLUNGER)
    axis = (np.arange(4) + 0.5) * 0.005
    block = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), -1).reshape(-1, 3)
    block += np.array([0.02, 0.07, 0.02])

    def run():
        sim = surge.Simulation(scene, backend=backend)
        n = sim.particle_count
        sim.advance_frame()
        with pytest.raises(ValueError, match="shape"):
            sim.add_particles(block[:, :2])
        with pytest.raises(ValueError, match="positions but"):
            sim.add_particles(block, np.zeros((3, 3)))
        bad = block.copy()
        bad[5, 1] = np.nan
        with pytest.raises(ValueError, match="position 5 is"):
            sim.add_particles(bad)
        assert sim.particle_count == n
        sim.add_particles(block, np.tile([0.0, -0.5, 0.0], (len(block), 1)))
        assert sim.particle_count == n + len(block)
        np.testing.assert_array_equal(sim.positions[n:], block.astype(np.float32))
        np.testing.assert_array_equal(sim.velocities[n:, 1], np.float32(-0.5))
        for _ in range(5):
            s = sim.advance_frame()
            assert s["particles"] == n + len(block), s
        return sim, n

    sim, n = run()
    x = sim.positions
    assert np.isfinite(x).all() and np.isfinite(sim.velocities).all()
    # After 5 frames (1/6 s) the block has fallen into the 6 cm pool: nothing is left up in the air.
    assert x[n:, 1].max() < 0.07, x[n:, 1].max()
    again, _ = run()
    np.testing.assert_array_equal(again.positions, x)
    np.testing.assert_array_equal(again.velocities, sim.velocities)

    # A declared capacity is a bound: ten more fit, the block does not.
    room = surge.Scene.from_toml(
        PLUNGER.read_text() + f"\n[solver]\nmax_particles = {n + 10}\n"
    )
    small = surge.Simulation(room, backend=backend)
    with pytest.raises(ValueError, match="solver.max_particles"):
        small.add_particles(block)
    small.add_particles(block[:10])
    assert small.particle_count == n + 10
