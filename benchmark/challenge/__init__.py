"""Running a challenge: publish a split's scenes without futures or anything else that names their shift,
keep the ground truth private, and audit the public copy for shortcuts.

- :mod:`benchmark.challenge.prepare`: ``prepare_challenge`` writes the public copy and the private
  ground truth.
- :mod:`benchmark.challenge.anonymize`: the per-scene rigid motion, renumbering and keyed ids.
- :mod:`benchmark.challenge.audit`: ``audit_leaks`` tries the cheap shortcuts on a copy and reports
  the OOD ROC-AUC of each.
"""

from __future__ import annotations

from benchmark.challenge.prepare import FUTURE_FIELDS, ChallengeSummary, challenge_key, prepare_challenge, public_scene

__all__ = ["FUTURE_FIELDS", "ChallengeSummary", "challenge_key", "prepare_challenge", "public_scene"]
