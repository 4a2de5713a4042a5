"""Late fusion of screener scores into a per-person screening confidence, and Acc_C19.

Two stages, both decision-level ("late"): no screener sees another's input.

1. Over time, per person and screener: the quality-weighted mean of its frame scores,
   ``m_k = sum_t q_t s_t / sum_t q_t``. Averaging (not summing) keeps a screener's persistent
   bias from growing into certainty as frames pile up, while its per-frame noise averages out;
   the weights let one close, frontal view outweigh several poor ones.
2. Across screeners, per person and marker: naive-Bayes addition of the independent screeners'
   log-odds, ``L_m = logit(prior) + sum_{k scoring m, observed} m_k``, and ``p_m = sigmoid(L_m)``.
   Differently biased screeners partly cancel each other's biases here.

The screening confidence of a person is the confidence of their weakest marker decision,
``c = min_m max(p_m, 1 - p_m)``; a person counts as screened once ``c > lambda``.

Acc_C19 (our definition; the paper gives only the name, Table II): the fraction of people in
the scene whose screening outcome is right. The outcome is "positive" when any symptom marker
(cough, flush) is decided present (``p_m > 0.5``) and the truth is positive when the person
carries any symptom marker. A person for whom some symptom marker was never observed by any
screener has no outcome and counts as wrong, so Acc_C19 measures coverage and correctness
together, like a detection accuracy in which a missed person is an error.
"""

from __future__ import annotations

import numpy as np

from seeknet_core.screening.observation import MARKERS, MarkerName


def temporal_mean(sum_weighted_scores: np.ndarray, sum_quality: np.ndarray) -> np.ndarray:
    """Quality-weighted mean score per (person, screener); NaN where never observed.

    Args:
        sum_weighted_scores: (N, K) sum over frames of quality * score, log-odds.
        sum_quality: (N, K) sum over frames of quality (0 where never observed).

    Returns:
        (N, K) float64 mean scores.
    """
    sum_quality = np.asarray(sum_quality, float)
    safe = np.where(sum_quality > 0.0, sum_quality, 1.0)
    return np.where(sum_quality > 0.0, np.asarray(sum_weighted_scores, float) / safe, np.nan)


def fuse(
    mean_scores: np.ndarray,
    screener_markers: tuple[MarkerName, ...],
    prior: float,
    markers: tuple[MarkerName, ...] = MARKERS,
) -> np.ndarray:
    """Late fusion across screeners: prior log-odds plus the sum of observed screener scores.

    Args:
        mean_scores: (N, K) per-screener temporal means, NaN where a screener never scored
            that person.
        screener_markers: (K,) the marker each screener scores.
        prior: prior probability of each marker, in (0, 1).
        markers: the M markers to fuse, in output column order.

    Returns:
        (N, M) float64 fused log-odds that each marker is present.
    """
    mean_scores = np.asarray(mean_scores, float)
    if mean_scores.ndim != 2 or mean_scores.shape[1] != len(screener_markers):
        raise ValueError(
            f"mean_scores must be (N, {len(screener_markers)}), got {mean_scores.shape}"
        )
    if not 0.0 < prior < 1.0:
        raise ValueError(f"prior must be in (0, 1), got {prior}")
    prior_log_odds = float(np.log(prior / (1.0 - prior)))
    evidence = np.nan_to_num(mean_scores, nan=0.0)
    fused = np.full((mean_scores.shape[0], len(markers)), prior_log_odds)
    for k, marker in enumerate(screener_markers):
        fused[:, markers.index(marker)] += evidence[:, k]
    return fused


def observed_markers(
    mean_scores: np.ndarray,
    screener_markers: tuple[MarkerName, ...],
    markers: tuple[MarkerName, ...] = MARKERS,
) -> np.ndarray:
    """(N, M) bool: whether any screener of each marker has scored each person."""
    seen = ~np.isnan(np.asarray(mean_scores, float))
    out = np.zeros((seen.shape[0], len(markers)), bool)
    for k, marker in enumerate(screener_markers):
        out[:, markers.index(marker)] |= seen[:, k]
    return out


def sigmoid(log_odds: np.ndarray) -> np.ndarray:
    """Probability from log-odds, elementwise."""
    return 1.0 / (1.0 + np.exp(-np.asarray(log_odds, float)))


def screening_confidence(probability: np.ndarray) -> np.ndarray:
    """Per-person confidence: the weakest marker decision, ``min_m max(p_m, 1 - p_m)``.

    Args:
        probability: (N, M) fused marker probabilities.

    Returns:
        (N,) confidence in [0.5, 1].
    """
    probability = np.asarray(probability, float)
    return np.min(np.maximum(probability, 1.0 - probability), axis=1)


def screening_outcome_correct(
    probability: np.ndarray,
    observed: np.ndarray,
    truth: np.ndarray,
    symptom_columns: tuple[int, ...],
) -> np.ndarray:
    """Per person, whether the screening outcome is right (the Acc_C19 numerator).

    Args:
        probability: (N, M) fused marker probabilities.
        observed: (N, M) bool, from :func:`observed_markers`.
        truth: (N, M) bool ground-truth markers.
        symptom_columns: the columns that make a person positive (cough, flush).

    Returns:
        (N,) bool; False for people with an unobserved symptom marker (no outcome).
    """
    columns = list(symptom_columns)
    decided = np.all(np.asarray(observed, bool)[:, columns], axis=1)
    predicted = np.any(np.asarray(probability, float)[:, columns] > 0.5, axis=1)
    actual = np.any(np.asarray(truth, bool)[:, columns], axis=1)
    return decided & (predicted == actual)
