"""ezc3d (PyPI) reads a cleaned take markerskin wrote as C3D; its labels, rate, units and every
sample must match the same take written as TRC (read here by hand, tab-separated).

    python3 scripts/c3d_check.py CLEAN.c3d CLEAN.trc
"""
import sys

import ezc3d
import numpy

c3d_path, trc_path = sys.argv[1:3]
c3d = ezc3d.c3d(c3d_path)
labels = [s.strip() for s in c3d["parameters"]["POINT"]["LABELS"]["value"]]
rate = float(c3d["parameters"]["POINT"]["RATE"]["value"][0])
units = c3d["parameters"]["POINT"]["UNITS"]["value"][0].strip()
points = c3d["data"]["points"][:3]  # [xyz, markers, frames]

lines = open(trc_path).read().splitlines()
trc_rate, _, frames, markers, trc_units = lines[2].split("\t")[:5]
names = [n.strip() for n in lines[3].split("\t")[2::3] if n.strip()]
rows = [l.split("\t") for l in lines[5:] if l.strip()]
trc = numpy.array([[float(c) if c.strip() else numpy.nan for c in r[2 : 2 + 3 * len(names)]] for r in rows])
trc = trc.reshape(len(rows), len(names), 3).transpose(2, 1, 0)  # [xyz, markers, frames]
scale = {"mm": 1.0, "cm": 10.0, "m": 1000.0}
c3d_mm = points * scale[units]
trc_mm = trc * scale[trc_units.strip()]

problems = []
if labels != names:
    problems.append(f"labels differ: {labels[:5]}… against {names[:5]}…")
if abs(rate - float(trc_rate)) > 1e-9:
    problems.append(f"rate {rate} against {trc_rate}")
if c3d_mm.shape != trc_mm.shape:
    problems.append(f"shape {c3d_mm.shape} against {trc_mm.shape}")
else:
    both = numpy.isfinite(c3d_mm) & numpy.isfinite(trc_mm)
    if (numpy.isfinite(c3d_mm) != numpy.isfinite(trc_mm)).any():
        problems.append("missing samples differ")
    worst = numpy.abs(c3d_mm[both] - trc_mm[both]).max()
    print(f"ezc3d {ezc3d.__version__ if hasattr(ezc3d, '__version__') else ''}: {len(labels)} points "
          f"({', '.join(l for l in labels if l.startswith('HEAD_'))}), {c3d_mm.shape[2]} frames at {rate} Hz, "
          f"units {units}; worst difference from the TRC {worst:.2e} mm")
    # TRC keeps 6 decimals of its unit; C3D floats 24 bits.
    if worst > 1e-3:
        problems.append(f"values differ by {worst} mm")
for p in problems:
    print("FAIL:", p)
sys.exit(1 if problems else 0)
