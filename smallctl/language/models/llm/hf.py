"""Local transformers causal LMs: the ``hf:PATH`` backend, also used by ``offline``.

The model is loaded from a local folder only (``local_files_only``, never
``trust_remote_code``), on CPU, in bfloat16 (measured 2-3x faster than float32 on the CPUs
smallctl targets). Prompts are wrapped in the tokenizer's chat template when it has one.

- ``yes_no``: one forward pass; the next-token probabilities of the single-token variants of
  "Yes" (``Yes``, `` Yes``, ``yes``, `` yes``) and of "No" give P(Yes) and P(No), summed over
  the variants; ``p_yes = P(Yes) / (P(Yes) + P(No))`` (the softmax normaliser cancels).
  Batched prompts that share a prefix (one constraint asked about many descriptions) run
  that prefix once and reuse its key/value cache.
- ``generate``: greedy decoding, special tokens dropped, stripped.
"""

from __future__ import annotations

import copy
import inspect
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import smallctl.language.models  # noqa: F401  (sets HF_HUB_OFFLINE before any Hugging Face import)
from smallctl.core.errors import ModelError, first_line
from smallctl.language.models.batching import length_sorted_batches
from smallctl.language.models.files import folder_fingerprint
from smallctl.language.models.llm.base import answer_for

YES_VARIANTS = ("Yes", " Yes", "yes", " yes")
NO_VARIANTS = ("No", " No", "no", " no")
DEFAULT_BATCH = 16
_MIN_SHARED_PREFIX = 16


def answer_token_ids(tokenizer: Any) -> tuple[list[int], list[int]]:
    """Token ids of the single-token Yes variants and No variants of ``tokenizer``.

    Variants that are more than one token are skipped; if none of a word's variants is a
    single token, its first token is used. Raises ModelError if Yes and No share a token.
    """

    def ids(variants: Sequence[str]) -> list[int]:
        encoded = [tokenizer.encode(v, add_special_tokens=False) for v in variants]
        single = [e[0] for e in encoded if len(e) == 1]
        return sorted(set(single or [encoded[0][0]]))

    yes, no = ids(YES_VARIANTS), ids(NO_VARIANTS)
    if set(yes) & set(no):
        raise ModelError("this tokenizer cannot tell Yes from No by their first token", "use another --llm model")
    return yes, no


class TransformersModel:
    """A transformers causal LM answering smallctl's two calls.

    Attributes:
        model_id: Stable id of the weights (part of every memo key).
        model: The ``PreTrainedModel`` (eval mode, CPU).
        tokenizer: Its tokenizer, padding on the left.
        batch_size: Prompts per forward pass in the ``*_many`` calls.
        share_prefix: Run a batch's common prompt prefix once and reuse its key/value cache
            in ``yes_no_many`` (False runs every prompt in full; same answers up to rounding).
    """

    def __init__(self, model: Any, tokenizer: Any, model_id: str, batch_size: int = DEFAULT_BATCH) -> None:
        self.model = model.eval()
        self.tokenizer = tokenizer
        self.model_id = model_id
        self.batch_size = batch_size
        self.share_prefix = True
        tokenizer.padding_side = "left"
        if tokenizer.pad_token_id is None:
            tokenizer.pad_token = tokenizer.eos_token
        self.yes_ids, self.no_ids = answer_token_ids(tokenizer)
        self._cache_argument = cache_keyword(model)

    def chat_text(self, prompt: str) -> str:
        """``prompt`` as the model sees it: in its chat template, ready for the answer."""
        if getattr(self.tokenizer, "chat_template", None):
            return self.tokenizer.apply_chat_template(
                [{"role": "user", "content": prompt}], add_generation_prompt=True, tokenize=False
            )
        return prompt

    def _encode(self, prompts: Sequence[str]) -> Any:
        texts = [self.chat_text(p) for p in prompts]
        templated = bool(getattr(self.tokenizer, "chat_template", None))
        return self.tokenizer(texts, return_tensors="pt", padding=True, add_special_tokens=not templated)

    def _token_ids(self, prompt: str) -> list[int]:
        templated = bool(getattr(self.tokenizer, "chat_template", None))
        return self.tokenizer(self.chat_text(prompt), add_special_tokens=not templated)["input_ids"]

    def _batches(self, prompts: Sequence[str]) -> list[list[int]]:
        """Indices of ``prompts`` grouped into batches of similar length (less padding)."""
        return length_sorted_batches([len(p) for p in prompts], self.batch_size)

    def yes_no_many(self, prompts: Sequence[str]) -> list[tuple[str, float]]:
        """``(answer, p_yes)`` per prompt, from the next-token logits of Yes vs No.

        Prompts are sorted by their tokens and batched in that order, so a batch's prompts
        usually share a long prefix (the same constraint, asked about many descriptions): that
        prefix is run once and its key/value cache reused by every prompt of the batch.
        """
        import torch

        ids = [self._token_ids(p) for p in prompts]
        order = sorted(range(len(prompts)), key=lambda i: ids[i])
        p_yes = [0.0] * len(prompts)
        prefix_cache: tuple[list[int], Any] | None = None
        with torch.inference_mode():
            for start in range(0, len(order), self.batch_size):
                batch = order[start : start + self.batch_size]
                sequences = [ids[i] for i in batch]
                shared = common_prefix_length(sequences)
                if self.share_prefix and len(batch) > 1 and shared >= _MIN_SHARED_PREFIX:
                    prefix = sequences[0][:shared]
                    if prefix_cache is None or prefix_cache[0] != prefix:
                        prefix_cache = (prefix, self._prefix_cache(prefix))
                    logits = self._last_logits_after_prefix(prefix_cache[1], shared, [s[shared:] for s in sequences])
                else:
                    logits = self._last_logits(sequences)
                yes = torch.logsumexp(logits[:, self.yes_ids], dim=-1)
                no = torch.logsumexp(logits[:, self.no_ids], dim=-1)
                for i, value in zip(batch, torch.sigmoid(yes - no).tolist()):
                    p_yes[i] = float(value)
        return [(answer_for(p), p) for p in p_yes]

    def _last_logits(self, sequences: list[list[int]]) -> Any:
        """Next-token logits (float32 ``[B, vocab]``) after each sequence, left-padded in one batch."""
        import torch

        width = max(len(s) for s in sequences)
        pad = self.tokenizer.pad_token_id
        input_ids = torch.tensor([[pad] * (width - len(s)) + s for s in sequences])
        mask = torch.tensor([[0] * (width - len(s)) + [1] * len(s) for s in sequences])
        positions = (mask.cumsum(-1) - 1).clamp(min=0)
        out = self.model(input_ids=input_ids, attention_mask=mask, position_ids=positions, logits_to_keep=1)
        return out.logits[:, -1].float()

    def _prefix_cache(self, prefix: list[int]) -> Any:
        """The key/value cache after running ``prefix`` once."""
        import torch

        return cache_of(self.model(input_ids=torch.tensor([prefix]), use_cache=True))

    def _last_logits_after_prefix(self, cache: Any, shared: int, suffixes: list[list[int]]) -> Any:
        """Next-token logits after ``prefix + suffix`` for each suffix, reusing the prefix's cache.

        The suffixes are right-padded; each row's logits are read at its own last token.
        """
        import torch

        width = max(len(s) for s in suffixes)
        pad = self.tokenizer.pad_token_id
        input_ids = torch.tensor([s + [pad] * (width - len(s)) for s in suffixes])
        mask = torch.tensor([[1] * (shared + len(s)) + [0] * (width - len(s)) for s in suffixes])
        positions = torch.arange(shared, shared + width).expand(len(suffixes), width)
        past = copy.deepcopy(cache)
        past.batch_repeat_interleave(len(suffixes))
        last = sorted({len(s) - 1 for s in suffixes})
        out = self.model(
            input_ids=input_ids,
            attention_mask=mask,
            position_ids=positions,
            use_cache=True,
            logits_to_keep=torch.tensor(last),
            **{self._cache_argument: past},
        )
        column = {position: k for k, position in enumerate(last)}
        rows = torch.arange(len(suffixes))
        return out.logits[rows, torch.tensor([column[len(s) - 1] for s in suffixes])].float()

    def generate_many(self, prompts: Sequence[str], max_tokens: int) -> list[str]:
        """The greedy answer to each prompt, at most ``max_tokens`` new tokens, stripped."""
        import torch

        answers = [""] * len(prompts)
        with torch.inference_mode():
            for batch in self._batches(prompts):
                inputs = self._encode([prompts[i] for i in batch])
                output = self.model.generate(
                    **inputs, max_new_tokens=max_tokens, do_sample=False, pad_token_id=self.tokenizer.pad_token_id
                )
                new = output[:, inputs["input_ids"].shape[1] :]
                for i, text in zip(batch, self.tokenizer.batch_decode(new, skip_special_tokens=True)):
                    answers[i] = text.strip()
        return answers

    def yes_no(self, prompt: str) -> tuple[str, float]:
        """``(answer, p_yes)`` for one prompt."""
        return self.yes_no_many([prompt])[0]

    def generate(self, prompt: str, max_tokens: int) -> str:
        """The greedy answer to one prompt."""
        return self.generate_many([prompt], max_tokens)[0]


def cache_keyword(model: Any) -> str:
    """The forward argument taking a key/value cache: ``cache`` (transformers 5) or ``past_key_values``."""
    return "cache" if "cache" in inspect.signature(model.forward).parameters else "past_key_values"


def cache_of(output: Any) -> Any:
    """The key/value cache a forward pass returned (``cache`` or, before transformers 5, ``past_key_values``)."""
    return output["cache"] if "cache" in output else output["past_key_values"]


def common_prefix_length(sequences: Sequence[Sequence[int]], keep: int = 1) -> int:
    """Length of the longest common prefix, leaving every sequence at least ``keep`` tokens of its own."""
    limit = min(len(s) for s in sequences) - keep
    length = 0
    while length < limit and all(s[length] == sequences[0][length] for s in sequences):
        length += 1
    return length


def load_transformers_folder(folder: Path, model_id: str, batch_size: int = DEFAULT_BATCH) -> TransformersModel:
    """Load a local causal-LM folder in bfloat16 on CPU, with no network and no remote code."""
    import torch
    from transformers import AutoModelForCausalLM, AutoTokenizer

    smallctl.language.models.quiet_transformers()
    try:
        tokenizer = AutoTokenizer.from_pretrained(str(folder), local_files_only=True, trust_remote_code=False)
        model = AutoModelForCausalLM.from_pretrained(
            str(folder), local_files_only=True, trust_remote_code=False, dtype=torch.bfloat16
        )
    except Exception as error:  # transformers raises many types for a bad folder
        reason = first_line(error)
        raise ModelError(
            f"cannot load the causal LM in {folder}: {reason}",
            "pass hf:PATH to a transformers model folder (config.json, weights, tokenizer)",
        ) from error
    return TransformersModel(model, tokenizer, model_id, batch_size)


def load_hf(path: str | Path) -> TransformersModel:
    """The ``hf:PATH`` backend: any local transformers causal-LM folder.

    Its model id is ``hf:<absolute path>@<content fingerprint>``. Raises ModelError for a
    missing folder, a folder without ``config.json``, or one transformers cannot load.
    """
    folder = Path(path).expanduser().resolve()
    if not folder.is_dir():
        raise ModelError(f"model folder {folder} not found", "pass hf:PATH to an existing transformers model folder")
    if not (folder / "config.json").is_file():
        raise ModelError(
            f"{folder} has no config.json, so it is not a transformers model folder",
            "pass hf:PATH to the folder holding config.json and the weights",
        )
    return load_transformers_folder(folder, f"hf:{folder}@{folder_fingerprint(folder)[:16]}")
