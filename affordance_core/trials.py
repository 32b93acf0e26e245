"""What every task's trials share: seeds from a stable id, the score of a variant's trials and their result.

A trial is one seeded, randomised attempt of a task with one tool (a blow at a
nail, a scoop of grains); a variant's score is the task's aggregate of its ten
trials binned at the task's resolution (``AGGREGATES``: their mode, thesis
4.7.1, or their mean), and the category of that score.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

TRIAL_STATUSES = ("ok", "miss", "negative", "unstable")
"""ok: the outcome was read; miss: the tool never reached what it acts on; negative: it came out below
zero (a nail pulled out); unstable: NaN state or a MuJoCo warning."""


@dataclass(frozen=True)
class TrialsResult:
    """A variant's trials and their score: each trial's outcome (in ``unit``) and status, their ``aggregate``
    (``score``: their mode or mean, binned), its category. ``aggregate`` and ``unit`` name the keys in
    ``to_dict`` (``mode_m`` for the mode of nail depths in m, ``mean_share`` for the mean share lifted)."""

    outcomes: tuple[float, ...]
    statuses: tuple[str, ...]
    score: float
    category: int
    unit: str = "m"
    aggregate: str = "mode"
    trials: tuple = field(default=(), repr=False)

    def to_dict(self) -> dict:
        """The score, its category and each trial's outcome and status."""
        return {f"{self.aggregate}_{self.unit}": self.score, "category": self.category,
                f"trials_{self.unit}": list(self.outcomes), "trial_status": list(self.statuses)}


def stable_seed(seed: str | int, trial: int) -> np.random.Generator:
    """A generator seeded from a stable id (a variant id string or an int) and the trial index."""
    digest = hashlib.sha256(f"{seed}".encode()).digest()
    return np.random.default_rng([int.from_bytes(digest[:8], "little"), int(trial)])


def binned_mode(values: Sequence[float], bin_width: float, n_trials: int | None = None) -> float:
    """Mode with epsilon ``bin_width`` (thesis 4.7.1): the most common whole bin, in the values' unit.

    Values are rounded to whole bins; non-finite and negative values count 0,
    and so does every missing trial up to ``n_trials``. Ties go to the smallest
    bin, as Matlab's ``mode`` does.
    """
    per_unit = 1.0 / bin_width  # exact for 1 mm (1000.0): v * 1000.0 and b / 1000.0 are what hammering has always used
    bins = [int(round(v * per_unit)) if math.isfinite(v) and v > 0 else 0 for v in values]
    bins += [0] * max(0, (n_trials or 0) - len(bins))
    if not bins:
        return 0.0
    found, counts = np.unique(np.array(bins), return_counts=True)
    return float(found[np.argmax(counts)]) / per_unit  # np.unique sorts, argmax takes the first (smallest) tie


def binned_mean(values: Sequence[float], bin_width: float, n_trials: int | None = None) -> float:
    """The mean rounded to a whole bin of ``bin_width``, in the values' unit: non-finite and negative values
    count 0, and so does every missing trial up to ``n_trials``. With edges halfway between bins it grades
    as the mean itself does."""
    kept = [v if math.isfinite(v) and v > 0 else 0.0 for v in values]
    kept += [0.0] * max(0, (n_trials or 0) - len(kept))
    if not kept:
        return 0.0
    per_unit = 1.0 / bin_width
    return float(math.floor(float(np.mean(kept)) * per_unit + 0.5)) / per_unit  # halves up, as the edges lie


AGGREGATES = {"mode": binned_mode, "mean": binned_mean}
"""How a task's trials make a variant's score (``TaskSpec.aggregate``): the mode, where the trials of one tool
scatter about one outcome (a nail's depth, thesis 4.7.1); the mean, where each trial succeeds or fails (a
pancake rides on the blade or slides off), so that a tool that lifts it in four tries of ten scores four
tenths of a lift, not the nothing of its six failures."""
