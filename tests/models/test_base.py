"""--llm spec parsing and the memoising wrapper's bookkeeping (with a counting test double)."""

from __future__ import annotations

import pytest

from smallctl.core.errors import ModelError
from smallctl.core.memo import Memo
from smallctl.language.models.llm.base import LanguageModel, LLMSpec, MemoisedModel, answer_for, parse_llm_spec


@pytest.mark.parametrize(
    ("spec", "parsed"),
    [
        ("offline", LLMSpec("offline")),
        ("smollm2", LLMSpec("smollm2")),
        ("hf:/models/llama", LLMSpec("hf", "/models/llama")),
        ("openai:http://127.0.0.1:8080/v1#smol", LLMSpec("openai", "http://127.0.0.1:8080/v1", "smol")),
        ("openai:https://example.invalid/v1/", LLMSpec("openai", "https://example.invalid/v1", None)),
    ],
)
def test_parse_llm_spec(spec, parsed):
    assert parse_llm_spec(spec) == parsed


@pytest.mark.parametrize("spec", ["", "gpt", "hf:", "openai:127.0.0.1:8080", "ollama:llama3"])
def test_bad_llm_spec_is_a_one_line_model_error(spec):
    with pytest.raises(ModelError) as caught:
        parse_llm_spec(spec)
    assert "\n" not in str(caught.value) and "--llm" in str(caught.value)


class CountingBackend:
    """Answers from the prompt's length; counts what it was asked (a double for the memo logic only)."""

    model_id = "double:1"

    def __init__(self) -> None:
        self.asked: list[str] = []

    def yes_no_many(self, prompts):
        self.asked += list(prompts)
        return [(answer_for(p), p) for p in (len(q) % 10 / 10 for q in prompts)]

    def generate_many(self, prompts, max_tokens):
        self.asked += list(prompts)
        return [q.upper()[:max_tokens] for q in prompts]

    def yes_no(self, prompt):
        return self.yes_no_many([prompt])[0]

    def generate(self, prompt, max_tokens):
        return self.generate_many([prompt], max_tokens)[0]


def test_memoised_model_asks_each_prompt_once_in_batches(tmp_path):
    backend = CountingBackend()
    assert isinstance(backend, LanguageModel)
    model = MemoisedModel(backend, Memo(tmp_path))
    first = model.yes_no_many(["aa", "b", "aa", "cccc"])
    assert backend.asked == ["aa", "b", "cccc"]
    assert first[0] == first[2]
    again = model.yes_no_many(["cccc", "dd", "b"])
    assert backend.asked[3:] == ["dd"]
    assert again[0] == first[3] and again[2] == first[1]
    assert model.misses == 4


def test_generate_is_memoised_per_max_tokens(tmp_path):
    backend = CountingBackend()
    model = MemoisedModel(backend, Memo(tmp_path))
    assert model.generate("hello", 3) == "HEL"
    assert model.generate("hello", 3) == "HEL"
    assert model.generate("hello", 5) == "HELLO"
    assert backend.asked == ["hello", "hello"]


def test_yes_no_and_generate_do_not_share_keys(tmp_path):
    backend = CountingBackend()
    model = MemoisedModel(backend, Memo(tmp_path))
    model.yes_no("x")
    model.generate("x", 4)
    assert backend.asked == ["x", "x"]
