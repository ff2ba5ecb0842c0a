"""Scoring room labels against ground truth: per-phase rates and confusion matrices.

A label is correct when it names the ground-truth room, *uncertain* when the agent
declined to answer, and wrong otherwise (the RatChat paper's three outcomes).
Steps whose ground truth is unknown (outside every room polygon) are not scored.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

UNCERTAIN = "uncertain"


def outcome_rates(truth: Sequence[str | None], predicted: Sequence[str | None]) -> dict:
    """Correct, uncertain and wrong fractions of the scored steps (``None`` = uncertain)."""
    if len(truth) != len(predicted):
        raise ValueError(f"{len(truth)} ground-truth labels but {len(predicted)} predictions")
    scored = [(t, p) for t, p in zip(truth, predicted) if t is not None]
    n = len(scored)
    if n == 0:
        return {"steps": 0, "accuracy": float("nan"), "uncertain_rate": float("nan"),
                "wrong_rate": float("nan")}
    uncertain = sum(1 for _, p in scored if p is None or p == UNCERTAIN)
    correct = sum(1 for t, p in scored if p == t)
    return {"steps": n, "accuracy": correct / n, "uncertain_rate": uncertain / n,
            "wrong_rate": (n - correct - uncertain) / n}


def confusion_matrix(truth: Sequence[str | None], predicted: Sequence[str | None],
                     concepts: Sequence[str]) -> np.ndarray:
    """Counts: rows = ground-truth concept, columns = predicted concept then 'uncertain'.

    Ground truths outside ``concepts`` are not counted; predictions outside it count
    as 'uncertain' only when they are None or 'uncertain' (anything else is an error).
    """
    index = {c: i for i, c in enumerate(concepts)}
    matrix = np.zeros((len(concepts), len(concepts) + 1), dtype=np.int64)
    for t, p in zip(truth, predicted):
        if t not in index:
            continue
        col = len(concepts) if p is None or p == UNCERTAIN else index.get(p)
        if col is None:
            raise ValueError(f"prediction {p!r} is not one of the concepts {list(concepts)}")
        matrix[index[t], col] += 1
    return matrix
