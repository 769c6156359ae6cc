"""Bakes a small dam break with Surge's Python bindings and plots the liquid's kinetic energy and
centre of mass over time into a PNG.

    pip install ./crates/surge-py matplotlib      # or: maturin develop -m crates/surge-py/Cargo.toml
    python examples/python/energy.py [OUT_DIR] [PNG]

OUT_DIR (default out/energy) receives what `surge run` would write (frame_NNNNNN.ply, stats.jsonl);
PNG defaults to OUT_DIR/energy.png. The energy is computed from the frames read back with
surge.read_frame, each particle carrying the scene's nominal particle mass.
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no display needed
import matplotlib.pyplot as plt
import numpy as np

import surge

ROOT = Path(__file__).resolve().parents[2]
out = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "out" / "energy"
png = Path(sys.argv[2]) if len(sys.argv) > 2 else out / "energy.png"

scene = surge.Scene.load(ROOT / "examples" / "scenes" / "dam_break.toml")
sim = surge.Simulation(scene, backend="cpu")
frames = 45  # 1.5 s at 30 fps: the column falls, runs along the floor and hits the far wall
sim.bake(out, frames=frames)

mass = scene.particle_mass
times, kinetic, potential, centre = [], [], [], []
for row in surge.read_stats(out):
    x, v = surge.read_frame(out / f"frame_{row['frame']:06d}.ply")
    times.append(row["time"])
    kinetic.append(0.5 * mass * float(np.sum(v.astype(np.float64) ** 2)))
    centre.append(x.astype(np.float64).mean(axis=0))
    potential.append(mass * 9.81 * float(np.sum(x[:, 1], dtype=np.float64)))
times, centre = np.array(times), np.array(centre)
potential = np.array(potential) - potential[0]

fig, (ax_e, ax_c) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
ax_e.plot(times, kinetic, label="kinetic energy")
ax_e.plot(times, -potential, "--", label="potential energy released")
ax_e.set_ylabel("energy (J)")
ax_e.legend()
ax_e.set_title(f"Surge dam break, {sim.particle_count} particles, CPU backend")
for axis, name in enumerate("xyz"):
    ax_c.plot(times, centre[:, axis], label=f"centre of mass {name}")
ax_c.set_xlabel("time (s)")
ax_c.set_ylabel("position (m)")
ax_c.legend()
fig.tight_layout()
png.parent.mkdir(parents=True, exist_ok=True)
fig.savefig(png, dpi=100)
print(f"{len(times)} frames from {out}; plot in {png}")
