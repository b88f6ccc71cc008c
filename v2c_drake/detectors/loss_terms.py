"""A detector's loss as a weighted sum of means, each kept as its sum and its count, so that
processes that each hold a share of a batch can add up the batch's loss exactly.

Every detector's loss (``loss_terms`` of each network) is Σ_k w_k · s_k / n_k: the term k's
sum ``s_k`` over its elements (pixels, crops, sampled references, proposals) and their count
``n_k``. One process computes it from its own sums and counts (``combine``); under torchrun
each process divides its sums by the counts of the whole batch, added over the processes
(``detectors.train``), so the processes' losses add up to the loss one process would compute,
and their averaged gradient is its gradient. An empty term (no positive reference, say) is 0.
"""

from __future__ import annotations

from typing import NamedTuple

import torch


class LossTerm(NamedTuple):
    """One mean of a loss: ``sum`` (a 0-d tensor in the graph) over ``count`` elements, counted
    ``weight`` times in the total."""

    sum: torch.Tensor
    count: int
    weight: float = 1.0


def combine(terms: dict[str, LossTerm], counts: torch.Tensor | None = None) -> torch.Tensor:
    """Σ weight · sum / count over ``terms``; ``counts`` (one per term, in order) in place of
    the terms' own counts (a whole batch's, when the terms are one process's share of it)."""
    counts = torch.tensor([float(t.count) for t in terms.values()]) if counts is None else counts
    return sum(t.weight * t.sum / max(float(n), 1.0) for t, n in zip(terms.values(), counts.tolist()))
