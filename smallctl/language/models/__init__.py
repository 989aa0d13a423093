"""The language models SMALL uses: a sentence encoder, the offline Yes/No models, decoder LLMs.

- :mod:`smallctl.language.models.encoder`: the sentence-transformers encoder (E_l, E_o).
- :mod:`smallctl.language.models.label_classifier`: the offline labeler (answers the label questions
  that condense l → l_c).
- :mod:`smallctl.language.models.cross_encoder`: the offline verifier (answers the verify question
  about a constraint and an agent's description).
- :mod:`smallctl.language.models.llm`: decoder LLMs run zero-shot as in the paper, behind one small
  interface (condense, verify): ``smollm2``, ``hf:PATH`` and ``openai:BASE_URL[#MODEL]``.

Importing this package sets ``HF_HUB_OFFLINE=1`` (unless the variable is already set), before
any Hugging Face library is imported through it: smallctl only ever loads local model files,
and a load must fail at once rather than wait on the network. It also turns off the Hugging
Face progress bars, and asks OpenMP threads to sleep rather than spin while they wait
(``OMP_WAIT_POLICY=PASSIVE``): on a shared 2-core machine spinning threads slow a decoder's
forward pass many times over (docs/decisions.md). That setting only takes effect if torch has
not been imported yet.
"""

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
os.environ.setdefault("HF_HUB_DISABLE_PROGRESS_BARS", "1")
os.environ.setdefault("TRANSFORMERS_NO_ADVISORY_WARNINGS", "1")


def quiet_transformers() -> None:
    """Silence transformers' progress bars and advisory warnings (smallctl prints its own progress)."""
    from transformers.utils import logging

    logging.disable_progress_bar()
    logging.set_verbosity_error()
