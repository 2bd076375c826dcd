"""The schematic is the same file in every process (issue 18: same input, same output).

Python salts ``hash`` of strings per process and a set of strings iterates in that salted order:
the schematic coloured link groups by ``hash`` and drew the grounded bodies in a set's order, so
two report runs gave two ``schematic.svg`` files. Two processes with different hash seeds must now
write the same bytes (matplotlib's own SVG ids are fixed by ``svg.hashsalt``, its date removed).
"""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DRAW = """
import hashlib, io, sys
import matplotlib
matplotlib.use("Agg")
matplotlib.rcParams["svg.hashsalt"] = "tbmdyn-test"
import tbmdyn
from tbmdyn.model.schematic import plot_schematic
fig = plot_schematic(tbmdyn.build(tbmdyn.load_machine()))
buf = io.BytesIO()
fig.savefig(buf, format="svg", metadata={"Date": None})
print(hashlib.sha256(buf.getvalue()).hexdigest())
"""


def digest(hash_seed: str) -> str:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src"), "PYTHONHASHSEED": hash_seed}
    proc = subprocess.run([sys.executable, "-c", DRAW], env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout.split()[-1]


def test_the_schematic_does_not_depend_on_the_hash_seed():
    assert digest("1") == digest("2") == digest("3")

