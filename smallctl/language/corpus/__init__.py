"""Generated training constraints for the offline cost model.

The cost model's condensing step is being turned into a cross-encoder that answers the
family's Yes/No label questions about a constraint ("Does it forbid stepping on water
tiles?", :func:`~smallctl.language.prompts.label_questions`). The hand-written ``finetune`` split,
the only constraints anything may be fitted on, is far too small for that. This package
writes as many labelled constraints as wanted, from a lexicon of names, metaphors and verbs
(:mod:`.lexicon`) and a grammar that turns labels into clauses and clauses into a text
(:mod:`.grammar`). Because every text is written *from* its labels, the labels are right by
construction; :mod:`.generate` balances the label sets and styles, keeps the output
deterministic for a seed, and keeps it apart from the shipped train and test texts.

The corpus stage, :mod:`smallctl.language.stages.corpus`, writes the generated constraints together
with the hand-written finetune ones as an artifact.
"""

from smallctl.language.corpus.generate import GENERATOR_VERSION, SOURCE, generate_constraints, label_sets

__all__ = ["GENERATOR_VERSION", "SOURCE", "generate_constraints", "label_sets"]
