"""Training runs: environments, rollouts, the trainer loop, checkpoints, run folders, evaluation.

``costs`` decides which cost an algorithm learns from; ``rollout`` collects experience (and,
with ``still``, which agents stood still: a diagnostic);
``trainer`` runs iterations; ``checkpoint`` and ``run`` make a run resumable and
self-describing; ``evaluate`` plays deterministic episodes.
"""
