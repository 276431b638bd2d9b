"""Regenerates filtfilt_cheeks_mouth_lend.json: SciPy's Butterworth design and zero-phase
filtering of a real trajectory, the reference for src/clean/filter.rs.

    python3 tests/data/clean/make_filtfilt_fixture.py   (from the repository root)
"""
import json
import os
import sys

import scipy
import scipy.signal as sig

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))
TRC = os.path.join(ROOT, "assets", "takes", "CheeksMoCap.trc")
OUT = os.path.join(ROOT, "tests", "data", "clean", "filtfilt_cheeks_mouth_lend.json")
MARKER = "Mouth_Lend"

lines = open(TRC).read().splitlines()
labels = [l for l in lines[3].split("\t")[2:] if l.strip()]
if lines[2].split("\t")[4].strip() != "cm":
    sys.exit("expected cm units")
m = labels.index(MARKER)
rows = [l.split("\t") for l in lines[5:] if l.strip()]
axes = [[float(r[2 + 3 * m + k]) * 0.01 for r in rows] for k in range(3)]

b, a = sig.butter(2, 0.08)
fixture = {
    "source": "assets/takes/CheeksMoCap.trc",
    "marker": MARKER,
    "units": "m",
    "scipy": scipy.__version__,
    "order": 2,
    "wn": 0.08,
    "b": list(map(float, b)),
    "a": list(map(float, a)),
    "input": {n: x for n, x in zip("xyz", axes)},
    "expected": {n: list(map(float, sig.filtfilt(b, a, x))) for n, x in zip("xyz", axes)},
    "designs": [],
}
for order, wn in [(4, 0.2), (1, 0.5), (8, 0.1), (3, 0.3)]:
    bb, aa = sig.butter(order, wn)
    fixture["designs"].append(
        {"order": order, "wn": wn, "b": list(map(float, bb)), "a": list(map(float, aa))}
    )
# json writes floats with repr(), which round-trips exactly.
with open(OUT, "w") as f:
    json.dump(fixture, f, indent=1)
    f.write("\n")
print(f"{OUT}: {len(axes[0])} samples")
