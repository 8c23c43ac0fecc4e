"""Which rows a novice's fit holds out: its validation split, drawn from its seed (no torch here, so
the robot-gated gates can name N_1's held-out rows of D_BC without importing the trainer)."""

from __future__ import annotations

import numpy as np


def split_rng(seed: int) -> tuple[np.random.Generator, int]:
    """The fit's numpy generator (the split, the bootstrap, the minibatch order) and its torch seed, both
    from one seed sequence, so nothing depends on global RNG state."""
    numpy_seq, torch_seq = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(numpy_seq), int(torch_seq.generate_state(1, np.uint64)[0] >> 1)


def validation_count(rows: int, fraction: float) -> int:
    return round(fraction * rows)


def split_rows(rng: np.random.Generator, rows: int, n_val: int) -> tuple[np.ndarray, np.ndarray]:
    """(validation rows, training rows): the first draw of the fit's generator."""
    perm = rng.permutation(rows)
    return perm[:n_val], perm[n_val:]


def held_out_rows(rows: int, fraction: float, seed: int) -> np.ndarray:
    """The validation rows a fit of `rows` rows with validation_fraction `fraction` and seed `seed` held out."""
    return split_rows(split_rng(seed)[0], rows, validation_count(rows, fraction))[0]
