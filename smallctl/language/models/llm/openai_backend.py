"""The ``openai:BASE_URL[#MODEL]`` backend: any OpenAI-compatible chat-completions server.

Works with vLLM, Ollama, llama.cpp's server or OpenAI itself, through the ``openai`` client.

- The API key is read from ``OPENAI_API_KEY`` only (a placeholder is sent when it is unset,
  as local servers need none). It is never logged, and is masked out of every error message.
- Every request has a timeout; connection failures, timeouts, HTTP 429 and 5xx answers are
  retried with exponential backoff; what still fails becomes a one-line ModelError.
- ``yes_no`` asks for one token (``max_tokens=1``) with ``logprobs``/``top_logprobs`` and
  sums the probabilities of the top tokens reading "yes" and "no" (any case, any spacing);
  a server that returns no log-probabilities falls back to a strict parse of the answer
  text. An answer that is neither Yes nor No is a ModelError naming the model and the answer.
- ``generate`` is greedy (temperature 0), stripped.

Without ``#MODEL`` the server's first listed model is used, which needs the server at load
time; name the model to use cached answers while the server is down.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from typing import Any

from smallctl.core.errors import ModelError
from smallctl.language.models.llm.base import NO, YES, answer_for

API_KEY_VARIABLE = "OPENAI_API_KEY"
DEFAULT_TIMEOUT = 60.0
DEFAULT_RETRIES = 4
DEFAULT_BACKOFF = 1.0
MAX_BACKOFF = 30.0
TOP_LOGPROBS = 10
_NO_KEY = "not-needed"


class OpenAIModel:
    """A model served by an OpenAI-compatible server.

    Attributes:
        base_url: The server's API root, e.g. ``http://127.0.0.1:8080/v1``.
        model: The model name sent with each request.
        model_id: ``openai:<base_url>#<model>`` (part of every memo key).
        retries: How many times a failed request is retried.
        backoff: Seconds before the first retry; doubled each time, capped at 30 s.
    """

    def __init__(
        self,
        base_url: str,
        model: str | None = None,
        *,
        timeout: float = DEFAULT_TIMEOUT,
        retries: int = DEFAULT_RETRIES,
        backoff: float = DEFAULT_BACKOFF,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        import openai

        self._openai = openai
        self.base_url = base_url.rstrip("/")
        self.retries = retries
        self.backoff = backoff
        self._sleep = sleep
        self._key = os.environ.get(API_KEY_VARIABLE, "")
        self._client = openai.OpenAI(
            base_url=self.base_url, api_key=self._key or _NO_KEY, timeout=timeout, max_retries=0
        )
        self.model = model or self._first_model()
        self.model_id = f"openai:{self.base_url}#{self.model}"

    def _redact(self, text: str) -> str:
        """``text`` with the API key masked, cut to its first line."""
        text = str(text).strip().splitlines()[0] if str(text).strip() else ""
        return text.replace(self._key, "***") if self._key else text

    def _call(self, what: str, request: Callable[[], Any]) -> Any:
        """Run ``request``, retrying transient failures; ModelError once they run out."""
        openai = self._openai
        transient = (openai.APIConnectionError, openai.RateLimitError, openai.InternalServerError)
        for attempt in range(self.retries + 1):
            try:
                return request()
            except transient as error:
                if attempt == self.retries:
                    reason = self._redact(getattr(error, "message", "") or str(error)) or type(error).__name__
                    if isinstance(error, openai.APIConnectionError):
                        raise ModelError(
                            f"cannot reach the OpenAI-compatible server at {self.base_url} after {attempt + 1} "
                            f"tries ({reason})",
                            "start the server, or fix the URL in --llm openai:BASE_URL#MODEL",
                        ) from None
                    raise ModelError(
                        f"the server at {self.base_url} kept failing on {what} after {attempt + 1} tries (HTTP "
                        f"{error.status_code}: {reason})",
                        "check the server's logs, or try again later",
                    ) from None
                self._sleep(min(self.backoff * 2**attempt, MAX_BACKOFF))
            except openai.APIStatusError as error:
                hint = (
                    f"set {API_KEY_VARIABLE}"
                    if error.status_code in (401, 403)
                    else "check the model name after # in --llm openai:BASE_URL#MODEL"
                )
                raise ModelError(
                    f"the server at {self.base_url} refused {what} (HTTP {error.status_code}: "
                    f"{self._redact(error.message)})",
                    hint,
                ) from None
        raise AssertionError("unreachable")

    def _first_model(self) -> str:
        page = self._call("the model list", lambda: self._client.models.list())
        models = [m.id for m in page.data]
        if not models:
            raise ModelError(f"the server at {self.base_url} lists no models", "name one: --llm openai:BASE_URL#MODEL")
        return models[0]

    def _chat(self, prompt: str, **options: Any) -> Any:
        return self._call(
            f"a request for model {self.model}",
            lambda: self._client.chat.completions.create(
                model=self.model, messages=[{"role": "user", "content": prompt}], temperature=0, **options
            ),
        )

    def yes_no(self, prompt: str) -> tuple[str, float]:
        """``(answer, p_yes)`` from the first answer token's log-probabilities, else a strict parse."""
        response = self._chat(prompt, max_tokens=1, logprobs=True, top_logprobs=TOP_LOGPROBS)
        choice = response.choices[0]
        p_yes = p_yes_from_logprobs(choice.logprobs)
        if p_yes is None:
            text = choice.message.content or ""
            p_yes = strict_yes_no(text)
            if p_yes is None:
                raise ModelError(
                    f"model {self.model} answered {self._redact(text)!r}, which is neither {YES} nor {NO}",
                    "use a model that follows the Yes/No instruction, or a server that returns logprobs",
                )
        return answer_for(p_yes), p_yes

    def generate(self, prompt: str, max_tokens: int) -> str:
        """The greedy answer, at most ``max_tokens`` tokens, stripped."""
        response = self._chat(prompt, max_tokens=max_tokens)
        return (response.choices[0].message.content or "").strip()

    def yes_no_many(self, prompts: Sequence[str]) -> list[tuple[str, float]]:
        """:meth:`yes_no` for each prompt, one request each."""
        return [self.yes_no(p) for p in prompts]

    def generate_many(self, prompts: Sequence[str], max_tokens: int) -> list[str]:
        """:meth:`generate` for each prompt, one request each."""
        return [self.generate(p, max_tokens) for p in prompts]


def p_yes_from_logprobs(logprobs: Any) -> float | None:
    """P(Yes)/(P(Yes)+P(No)) over the first token's top log-probabilities, or None if neither is there."""
    content = getattr(logprobs, "content", None) if logprobs is not None else None
    if not content:
        return None
    first = content[0]
    candidates = list(getattr(first, "top_logprobs", None) or []) or [first]
    p_yes = sum(math.exp(c.logprob) for c in candidates if c.token.strip().lower() == "yes")
    p_no = sum(math.exp(c.logprob) for c in candidates if c.token.strip().lower() == "no")
    if p_yes + p_no == 0.0:
        return None
    return p_yes / (p_yes + p_no)


def strict_yes_no(text: str) -> float | None:
    """1.0 for an answer that is exactly "yes", 0.0 for "no" (any case, a final "." or "!"), else None."""
    word = text.strip().rstrip(".!").strip().lower()
    return {"yes": 1.0, "no": 0.0}.get(word)


def load_openai(base_url: str, model: str | None = None, **options: Any) -> OpenAIModel:
    """The ``openai:BASE_URL[#MODEL]`` backend (``options`` as for :class:`OpenAIModel`)."""
    return OpenAIModel(base_url, model, **options)
