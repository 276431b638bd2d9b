"""Cleans a take, animates the embedded head with it and plots one marker's trajectory.

    python python/examples/plot_marker.py [OUT.png]
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import markerskin as ms  # noqa: E402

raw = ms.read_take(ms.asset("assets/takes/CheeksMoCap.trc"))
clean, head, report = ms.clean(raw, "animface41")
print(f"cleaned: {report['markers_out']} markers, {clean.frames} frames at {clean.rate_hz} Hz")

mesh = ms.load_mesh(ms.asset("assets/LeePerrySmith.glb"))
take, track, r, b = ms.prepare(mesh, raw, ms.asset("assets/correspondences/LeePerrySmith.toml"))
frames = ms.Engine(mesh, b, r, gpu=False).deform(take, frames=list(range(0, take.frames, 6)), head_track=track)
print(f"animated: {frames.shape[0]} frames of {frames.shape[1]} vertices")

marker = clean.labels.index("Mouth_Lend")
t = np.arange(clean.frames) / clean.rate_hz
xyz = clean.positions[:, marker, :] * 1000.0
fig, ax = plt.subplots(figsize=(8, 3.5))
for k, axis in enumerate("xyz"):
    ax.plot(t, xyz[:, k] - np.nanmean(xyz[:, k]), label=axis)
ax.set_xlabel("s")
ax.set_ylabel("mm from its mean")
ax.set_title("Mouth_Lend, cleaned (head motion off)")
ax.legend()
fig.tight_layout()
out = sys.argv[1] if len(sys.argv) > 1 else "mouth_lend.png"
fig.savefig(out, dpi=100)
print(f"plot: {out}")
