"""Discover subtasks by NMF of a task basis: the four rooms, the rank, and a 10^5-state grid by regions.

Run it with ``python examples/discover_subtasks.py``; ``--quick`` uses a 40 x 40 grid instead of 320 x 320
for the last part. It shows:

1. ``SubtaskNMF`` (a scikit-learn estimator; the thesis' settings by default, appendix A.3) factorising
   the four-room task basis ``Z ~ D W`` (Eqn 3.9-3.11): with ``k = 4`` the subtasks are the rooms;
2. the rank read off the basis: Gavish-Donoho's hard threshold and the groups of equal singular values;
3. scikit-learn habits: ``clone`` and ``set_params`` for a family of fits;
4. a graph too big for the ``n x n`` basis (the 320 x 320 grid would need 77 GiB): a basis of region tasks
   (``TaskBasis.from_regions``) factorised by the same estimator, in seconds.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from sklearn.base import clone
from sklearn.metrics import adjusted_rand_score

import hlmdp.domains as D
from hlmdp.subtasks import SubtaskNMF, gavish_donoho_rank, spectrum_groups
from hlmdp.tasks import TaskBasis


def four_room_grid(side: int):
    """A ``side x side`` grid cut into four rooms by a wall cross with one doorway in each wall segment.

    Returns the LMDP and each interior state's room (0-3 by quadrant, -1 on a doorway)."""
    h = side // 2
    free = np.ones((side, side), dtype=bool)
    free[h, :] = free[:, h] = False
    far = h + 1 + (side - h - 1) // 2
    doors = [(h, h // 2), (h, far), (h // 2, h), (far, h)]
    for r, c in doors:
        free[r, c] = True
    lm = D.grid(["".join("." if f else "#" for f in row) for row in free], name=f"four_room_grid{side}")
    rooms = np.where(lm.coords[:, 0] < h, 0, 2) + np.where(lm.coords[:, 1] < h, 0, 1)
    rooms[lm.cell_index(doors)] = -1
    return lm, rooms


def room_agreement(rooms: np.ndarray, D_: np.ndarray) -> float:
    """Adjusted Rand index of the states' strongest subtask against the rooms (doorways left out)."""
    keep = rooms >= 0
    return float(adjusted_rand_score(rooms[keep], D_.argmax(axis=1)[keep]))


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a 40 x 40 grid for the region basis")
    args = parser.parse_args(argv)

    # 1. The full basis of singleton-goal tasks: Z[:, j] is the desirability of "reach state j".
    lm = D.four_rooms()
    Z = TaskBasis.from_lmdp(lm).Z  # (104, 104)
    nmf = SubtaskNMF(4).fit(Z)  # D_ (104, 4): one column per subtask; W_ (4, 104)
    ari = room_agreement(lm.meta["rooms"], nmf.D_)
    print(f"four rooms, k = 4: subtasks vs rooms, adjusted Rand index {ari:.2f}")

    # 2. How many subtasks? Singular values above the Gavish-Donoho threshold, and the symmetric
    #    multiplets of the spectrum (four rooms has the symmetry of a square).
    s = np.linalg.svd(Z, compute_uv=False)
    rank = gavish_donoho_rank(Z)
    print(f"Gavish-Donoho rank {rank}; first groups of equal singular values {spectrum_groups(s)[:6]}")

    # 3. A family of fits: clone keeps every parameter, set_params changes some. The divergence is the
    #    generalised KL of Eqn 3.11 between Z and the reconstruction D_ W_ (= inverse_transform(D_)).
    fits = {k: clone(nmf).set_params(n_components=k, max_iter=500).fit(Z) for k in (2, 4, 8)}
    for k, fit in fits.items():
        print(f"k = {k}: divergence {fit.divergence_:.1f} after {fit.n_iter_} iterations")

    # 4. Region tasks: L connected regions, q_B = 1 on the shadows of a region's states; O(n L) memory.
    side = 40 if args.quick else 320
    big, rooms = four_room_grid(side)
    start = time.perf_counter()
    regions = TaskBasis.from_regions(big, 16, seed=0)
    big_nmf = SubtaskNMF(4).fit(regions.Z)
    seconds = time.perf_counter() - start
    big_ari = room_agreement(rooms, big_nmf.D_)
    print(
        f"{side} x {side} four-room grid ({big.n_interior} states), 16 region tasks: rooms found with "
        f"adjusted Rand index {big_ari:.2f} in {seconds:.1f} s"
    )
    return {"ari": ari, "rank": rank, "big_ari": big_ari, "n_big": big.n_interior, "fits": fits}


if __name__ == "__main__":
    main()
