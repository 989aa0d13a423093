"""The decoder-LLM interface, ``--llm SPEC`` parsing, and the memoising wrapper.

Every backend answers two kinds of call:

- ``yes_no(prompt) -> (answer, p_yes)``: ``p_yes = P(Yes) / (P(Yes) + P(No))`` from the
  next-token probabilities wherever the backend exposes them; ``answer`` is ``"Yes"`` iff
  ``p_yes >= 0.5``.
- ``generate(prompt, max_tokens) -> str``: greedy decoding, stripped.

plus batched forms of both (``yes_no_many``, ``generate_many``), which local backends run as
real batches and remote ones as a loop. :class:`MemoisedModel` puts a :class:`~smallctl.core.memo.Memo`
in front of a backend: each call is keyed by (model id, :data:`~smallctl.language.prompts.PROMPT_VERSION`,
call kind, prompt[, max_tokens]) and computed once, ever, per workspace.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol, runtime_checkable

from smallctl.core.errors import ModelError
from smallctl.core.memo import Memo
from smallctl.language.prompts import PROMPT_VERSION

YES, NO = "Yes", "No"


def answer_for(p_yes: float) -> str:
    """The answer a Yes-probability stands for: ``"Yes"`` iff ``p_yes >= 0.5``."""
    return YES if p_yes >= 0.5 else NO


@runtime_checkable
class LanguageModel(Protocol):
    """A decoder LLM as the language stages use it.

    Attributes:
        model_id: Stable id of the model and its weights (it changes when the weights do);
            part of every memo key.
    """

    model_id: str

    def yes_no(self, prompt: str) -> tuple[str, float]:
        """``("Yes"|"No", p_yes)`` for a question to be answered with one word."""
        ...

    def generate(self, prompt: str, max_tokens: int) -> str:
        """The greedy answer to ``prompt``, at most ``max_tokens`` tokens, stripped."""
        ...

    def yes_no_many(self, prompts: Sequence[str]) -> list[tuple[str, float]]:
        """:meth:`yes_no` for each prompt, in order."""
        ...

    def generate_many(self, prompts: Sequence[str], max_tokens: int) -> list[str]:
        """:meth:`generate` for each prompt, in order."""
        ...


@dataclass(frozen=True)
class LLMSpec:
    """A parsed ``--llm`` value.

    Attributes:
        kind: ``"offline"`` (the trained cross-encoders, no decoder), ``"smollm2"``, ``"hf"`` or
            ``"openai"``.
        target: ``""`` for offline and smollm2; the model folder for hf; the base URL for openai.
        model: The model name after ``#`` for openai, else None.
    """

    kind: Literal["offline", "smollm2", "hf", "openai"]
    target: str = ""
    model: str | None = None


_SPEC_HINT = 'use --llm offline, --llm smollm2, --llm hf:PATH or --llm "openai:BASE_URL[#MODEL]"'


def parse_llm_spec(spec: str) -> LLMSpec:
    """Parse ``offline``, ``smollm2``, ``hf:PATH`` or ``openai:BASE_URL[#MODEL]``; ModelError otherwise."""
    spec = spec.strip()
    if spec in ("offline", "smollm2"):
        return LLMSpec(spec)  # type: ignore[arg-type]
    kind, sep, rest = spec.partition(":")
    if not sep or kind not in ("hf", "openai"):
        raise ModelError(f"unknown --llm value {spec!r}", _SPEC_HINT)
    if kind == "hf":
        if not rest:
            raise ModelError("--llm hf: needs a model folder, e.g. hf:/models/Llama-3-8B-Instruct", _SPEC_HINT)
        return LLMSpec("hf", rest)
    url, _, model = rest.partition("#")
    if not url.startswith(("http://", "https://")):
        raise ModelError(
            f"--llm openai: needs an http(s) base URL, got {url!r}", 'e.g. "openai:http://127.0.0.1:8080/v1#my-model"'
        )
    return LLMSpec("openai", url.rstrip("/"), model or None)


class MemoisedModel:
    """A backend with every call answered from, or stored into, a memo.

    Attributes:
        backend: The model that computes answers on a memo miss.
        memo: The cache.
        misses: How many prompts the backend itself has answered (for tests and benchmarks).
    """

    def __init__(self, backend: LanguageModel, memo: Memo) -> None:
        self.backend = backend
        self.memo = memo
        self.misses = 0

    @property
    def model_id(self) -> str:
        """The backend's model id."""
        return self.backend.model_id

    def _parts(self, kind: str, prompt: str, *extra: Any) -> tuple[Any, ...]:
        return (self.backend.model_id, PROMPT_VERSION, kind, prompt, *extra)

    def _many(
        self, kind: str, prompts: Sequence[str], compute: Callable[[list[str]], list[Any]], *extra: Any
    ) -> list[Any]:
        """Answers for ``prompts``: cached ones from the memo, the rest computed in one batch."""
        found: dict[str, Any] = {}
        for prompt in dict.fromkeys(prompts):
            value = self.memo.get(self._parts(kind, prompt, *extra))
            if value is not None:
                found[prompt] = value
        missing = [prompt for prompt in dict.fromkeys(prompts) if prompt not in found]
        if missing:
            self.misses += len(missing)
            for prompt, value in zip(missing, compute(missing)):
                found[prompt] = self.memo.get_or_compute(self._parts(kind, prompt, *extra), lambda v=value: v)
        return [found[prompt] for prompt in prompts]

    def yes_no_many(self, prompts: Sequence[str]) -> list[tuple[str, float]]:
        """Memoised :meth:`LanguageModel.yes_no_many`."""
        values = self._many("yes_no", prompts, lambda ps: [list(v) for v in self.backend.yes_no_many(ps)])
        return [(str(answer), float(p_yes)) for answer, p_yes in values]

    def generate_many(self, prompts: Sequence[str], max_tokens: int) -> list[str]:
        """Memoised :meth:`LanguageModel.generate_many`."""
        return self._many("generate", prompts, lambda ps: self.backend.generate_many(ps, max_tokens), max_tokens)

    def yes_no(self, prompt: str) -> tuple[str, float]:
        """Memoised :meth:`LanguageModel.yes_no`."""
        return self.yes_no_many([prompt])[0]

    def generate(self, prompt: str, max_tokens: int) -> str:
        """Memoised :meth:`LanguageModel.generate`."""
        return self.generate_many([prompt], max_tokens)[0]
