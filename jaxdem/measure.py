"""What a tensile history tells (DESIGN §3): apparent modulus, UTS, stop rules."""

from __future__ import annotations

import numpy as np

MODULUS_WINDOW = 2e-4  # strain window of the apparent modulus fit


def apparent_modulus(history: dict, window: float = MODULUS_WINDOW) -> float:
    """Least-squares slope of σ̄ against ε over 0 ≤ ε ≤ window, or up to the first broken
    bond if earlier [Pa]; NaN when fewer than 3 records fall in the window."""
    eps, sig, br = history["strain"], history["stress"], history["broken_ratio"]
    limit = window
    if np.any(br > 0):
        limit = min(limit, eps[np.argmax(br > 0)])
    sel = (eps >= 0) & (eps <= limit)
    if np.count_nonzero(sel) < 3:
        return float("nan")
    return float(np.polyfit(eps[sel], sig[sel], 1)[0])


def peak(history: dict) -> dict:
    """UTS = max σ̄, with the strain and strain rate at which it occurs."""
    k = int(np.argmax(history["stress"]))
    return dict(uts=float(history["stress"][k]), strain_at_uts=float(history["strain"][k]),
                strain_rate_at_uts=float(history["strain_rate"][k]), time_at_uts=float(history["time"][k]))


def broken_stop(history: dict, drop: float = 0.01, settle: int = 10,
                settle_tol: float = 0.01) -> str | None:
    """'broken' once, after the peak, σ̄ averaged over the last `settle` records has fallen
    below `drop`·UTS and the broken ratio has grown by less than `settle_tol` (relative)
    over them. After fracture σ̄ rings about zero and loose DEs near the cracks keep
    breaking a few bonds, so the average over a window (one t_eq in `tensile_test`) and a
    relative tolerance make "has vanished and no longer changes" decidable."""
    sig, br = history["stress"], history["broken_ratio"]
    n = max(int(settle), 3)
    if br[-1] <= 0 or sig.size < n + 1:
        return None
    k = int(np.argmax(sig))
    uts = sig[k]
    if uts <= 0 or sig.size - 1 - k < n:
        return None
    if abs(sig[-n:].mean()) >= drop * uts or br[-1] - br[-n] > settle_tol * br[-1]:
        return None
    return "broken"


def fragments(n_particles: int, pairs: np.ndarray, intact: np.ndarray) -> np.ndarray:
    """Sizes (DE counts, largest first) of the connected components of the intact bonds."""
    import scipy.sparse as sp
    import scipy.sparse.csgraph as csgraph
    p = pairs[np.asarray(intact, bool)]
    adj = sp.coo_matrix((np.ones(len(p)), (p[:, 0], p[:, 1])), shape=(n_particles, n_particles))
    _, label = csgraph.connected_components(adj, directed=False)
    return np.sort(np.bincount(label))[::-1]
