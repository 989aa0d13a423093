"""The shared model options of the language commands: which options each gets, and what they carry."""

from __future__ import annotations

import inspect

import pytest

from smallctl.app.commands.language_options import with_model_options
from smallctl.language.config import LanguageConfig


def _command(env: str, language: LanguageConfig = LanguageConfig(), force: bool = False) -> None:
    _command.received = (env, language, force)  # type: ignore[attr-defined]


def test_chosen_options_replace_the_language_parameter_in_place() -> None:
    wrapped = with_model_options("llm", "no_verify")(_command)
    assert list(inspect.signature(wrapped).parameters) == ["env", "llm", "no_verify", "force"]
    wrapped("grid", llm="hf:/models/llama", no_verify=True, force=True)
    env, language, force = _command.received  # type: ignore[attr-defined]
    assert (env, force) == ("grid", True)
    assert language == LanguageConfig(llm="hf:/models/llama", no_verify=True)


def test_no_names_means_every_model_option() -> None:
    wrapped = with_model_options()(_command)
    names = list(inspect.signature(wrapped).parameters)
    assert names == ["env", "encoder", "llm", "no_finetune", "no_condense", "no_verify", "force"]
    wrapped("goal", encoder="/enc", llm="offline", no_finetune=True, no_condense=False, no_verify=True)
    language = _command.received[1]  # type: ignore[attr-defined]
    assert (language.encoder, language.no_finetune, language.no_verify, language.no_condense) == (
        "/enc",
        True,
        True,
        False,
    )


def test_unknown_option_names_and_missing_language_parameter_are_errors() -> None:
    with pytest.raises(ValueError, match="not model options: \\['temperature'\\]"):
        with_model_options("llm", "temperature")

    def no_language(env: str) -> None:
        pass

    with pytest.raises(TypeError, match="no 'language' parameter"):
        with_model_options("llm")(no_language)
