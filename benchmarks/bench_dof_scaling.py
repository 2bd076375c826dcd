"""Cost per Newmark step against the number of DOFs, dense path vs sparse path, and the crossover.

The machines are drive trains of the general body/link layer (:mod:`tbmdyn.model.drivetrain`):
a cutterhead ring driven by four pinions through meshes with a mesh stiffness (time-varying,
rectangular wave), each pinion on a motor through a finely divided shaft (a chain of inertias and
springs); the shafts are divided further to reach 64 to ~2,000 DOF. Rayleigh damping.

Each path's cost per step is the CPU time of the steps after the first chunk of two mesh periods
(the one-off work, the inverses or LU factors of every contact state, is all in that chunk); the
figure of each size is the sparse/dense ratio of the same run (its bound: the dense path). The
crossover is where that ratio crosses 1, interpolated linearly in the size between the last size
where the dense path wins and the first where the sparse one does; the automatic choice
(``SPARSE_MIN_DOF``) should sit at it (near it the two paths cost within ~10 % of each other).
"""

from __future__ import annotations

import itertools
import time

import numpy as np

SIZES = (64, 128, 160, 192, 224, 256, 512, 1024, 2048)
PINIONS = 4
DT = 1e-4
MESH_HZ = 37.3
WARM_STEPS = 600  # two mesh periods: every contact state met


def drive_train(n_target: int):
    """M, C, K (mean mesh stiffness included) and the mesh variation of a drive train of about
    ``n_target`` DOFs: ring + PINIONS x (pinion, shaft inertias, motor)."""
    from tbmdyn.analysis.newmark import MeshVariation
    from tbmdyn.model.drivetrain import DriveTrain, Mesh, Node, Shaft

    per_branch = max(2, -(-(n_target - 1) // PINIONS))
    inner = per_branch - 2
    nodes = [Node("ring", 4.0e4, radius=2.0)]
    shafts, meshes = [], []
    for p in range(PINIONS):
        names = [f"pinion{p}", *[f"shaft{p}_{i}" for i in range(inner)], f"motor{p}"]
        nodes.append(Node(names[0], 0.8, radius=0.2))
        nodes += [Node(nm, 0.05) for nm in names[1:-1]]
        nodes.append(Node(names[-1], 3.0))
        k_seg = 2.0e6 * (inner + 1)  # the whole shaft keeps 2e6 N m/rad
        shafts += [Shaft(f"s{p}_{i}", a, b, stiffness=k_seg) for i, (a, b) in enumerate(itertools.pairwise(names))]
        meshes.append(Mesh(f"mesh{p}", "ring", names[0], stiffness=6.0e8))
    shafts.append(Shaft("foundation", "ring", None, stiffness=5.0e7))
    mats = DriveTrain("bench", tuple(nodes), tuple(shafts), tuple(meshes)).assemble().matrices
    rows = [i for i, g in enumerate(mats.link_groups) if g == "mesh"]
    G, k_mean = mats.G[rows], mats.k[rows]
    mesh = MeshVariation.rectangular(G, k_mean, frequency_hz=MESH_HZ, contact_ratio=1.6,
                                     phase=np.arange(PINIONS) / PINIONS)
    M, K = mats.M, mats.K
    C = 0.2 * M + 2.0e-5 * K
    return M, C, K, mesh


def per_step(M, C, K, mesh, solver: str, steps: int) -> float:
    """Thread CPU time per step after the first chunk (which meets every contact state and holds
    all the one-off work), s: the kernel runs in this thread, and CPU time is less disturbed than
    wall time by the other work of a shared machine."""
    from tbmdyn.analysis.newmark import integrate

    n = M.shape[0]
    total = WARM_STEPS + steps
    f = np.zeros((total + 1, n))
    f[:, -1] = 1.0e4 * (1.0 + 0.1 * np.sin(2 * np.pi * 3.0 * DT * np.arange(total + 1)))
    marks: list[tuple[int, float]] = []
    integrate(M, C, K, f, DT, total, mesh=mesh, output_every=10, solver=solver, chunk_steps=WARM_STEPS + 1,
              on_chunk=lambda done, _: marks.append((done, time.thread_time())))
    (s0, t0), (s1, t1) = marks[0], marks[-1]
    return (t1 - t0) / (s1 - s0)


def interpolated_crossover(ratios: list[tuple[int, float]]) -> float | None:
    """The size (DOF) where the sparse/dense ratio reaches 1, linear between the last size above 1
    before the first below it; None if the sparse path never wins."""
    for (n0, r0), (n1, r1) in itertools.pairwise(ratios):
        if r0 >= 1.0 > r1:
            return n0 + (r0 - 1.0) / (r0 - r1) * (n1 - n0)
    return None


def run() -> list[dict]:
    from tbmdyn.analysis.newmark.sparse import SPARSE_MIN_DOF

    M, C, K, mesh = drive_train(64)
    for solver in ("dense", "sparse"):  # compile (or load) both kernels first
        per_step(M, C, K, mesh, solver, 10)
    rows, crossover, ratios = [], None, []
    for size in SIZES:
        M, C, K, mesh = drive_train(size)
        n = M.shape[0]
        steps = int(min(20000, max(1000, 4e8 / n**2)))
        dense = per_step(M, C, K, mesh, "dense", steps)
        sparse = per_step(M, C, K, mesh, "sparse", steps)
        ratios.append((n, sparse / dense))
        if crossover is None and sparse < dense:
            crossover = n
        rows += [
            {"metric": f"{n} DOF dense", "value": dense * 1e6, "unit": "us/step", "note": f"{steps} steps, CPU time"},
            {"metric": f"{n} DOF sparse", "value": sparse * 1e6, "unit": "us/step", "note": f"{steps} steps, CPU time"},
            {"metric": f"{n} DOF sparse/dense", "value": sparse / dense, "unit": "x",
             "note": "< 1: the sparse path wins"},
        ]
    rows.append({"metric": "crossover (first size where sparse wins)", "value": crossover, "unit": "DOF",
                 "note": f"automatic choice from SPARSE_MIN_DOF = {SPARSE_MIN_DOF}; shared machine"})
    rows.append({"metric": "crossover, interpolated (sparse/dense = 1)", "value": interpolated_crossover(ratios),
                 "unit": "DOF", "note": f"SPARSE_MIN_DOF = {SPARSE_MIN_DOF}"})
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
