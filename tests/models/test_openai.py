"""The openai: backend against a real llama.cpp server on loopback, and its failure handling.

The real server is xllamacpp (llama.cpp's server, in-process) serving the offline GGUF. The
failure cases use a tiny scripted HTTP server on loopback as a test double.
"""

from __future__ import annotations

import gc
import json
import logging
import socket
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from smallctl.core.errors import ModelError
from smallctl.core.memo import Memo
from smallctl.core.workspace import Workspace
from smallctl.language.models.llm import MemoisedModel, load_llm
from smallctl.language.models.llm.offline import gguf_path
from smallctl.language.models.llm.openai_backend import OpenAIModel
from smallctl.language.prompts import verify_prompt

PROMPT = verify_prompt("Never stand on a water tile.", "Agent is on a water tile. The tile ahead is lava.")


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture(scope="module")
def llama_server():
    """llama.cpp's OpenAI-compatible server on loopback, serving SmolLM2-135M's GGUF."""
    xllamacpp = pytest.importorskip("xllamacpp")
    params = xllamacpp.CommonParams()
    params.model.path = str(gguf_path())
    params.hostnames = ["127.0.0.1"]
    params.port = _free_port()
    params.n_ctx = 1024
    params.n_parallel = 1
    params.cpuparams.n_threads = 1
    params.cpuparams_batch.n_threads = 1
    server = xllamacpp.Server(params)
    yield f"http://127.0.0.1:{params.port}/v1"
    del server
    gc.collect()


def test_yes_no_and_generate_against_a_real_server(llama_server, tmp_path):
    model = OpenAIModel(llama_server, "smollm2", timeout=60, retries=1)
    answer, p_yes = model.yes_no(PROMPT)
    assert 0.0 < p_yes < 1.0  # from log-probabilities, not a parsed word
    assert answer == ("Yes" if p_yes >= 0.5 else "No")
    text = model.generate("Name a colour.", 8)
    assert isinstance(text, str) and text and text == text.strip()
    memoised = load_llm(f"openai:{llama_server}#smollm2", workspace=Workspace(tmp_path), memo=Memo(tmp_path / "cache"))
    assert isinstance(memoised, MemoisedModel) and memoised.model_id == f"openai:{llama_server}#smollm2"
    assert memoised.yes_no(PROMPT) == memoised.yes_no(PROMPT) and memoised.misses == 1


def test_the_model_name_defaults_to_the_servers_first(llama_server):
    model = OpenAIModel(llama_server, timeout=30, retries=0)
    assert model.model and model.model_id == f"openai:{llama_server}#{model.model}"


class ScriptedServer:
    """A loopback HTTP server answering each request with the next scripted (status, body)."""

    def __init__(self, script: list[tuple[int, dict]]) -> None:
        self.script = list(script)
        self.requests: list[dict] = []
        owner = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):  # noqa: N802 (http.server's naming)
                length = int(self.headers.get("Content-Length", 0))
                owner.requests.append(
                    {
                        "path": self.path,
                        "auth": self.headers.get("Authorization"),
                        "body": json.loads(self.rfile.read(length)),
                    }
                )
                status, body = owner.script.pop(0) if len(owner.script) > 1 else owner.script[0]
                data = json.dumps(body).encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def log_message(self, *args):
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def scripted():
    servers = []

    def start(script):
        servers.append(ScriptedServer(script))
        return servers[-1]

    yield start
    for server in servers:
        server.close()


def completion(content: str, top: list[tuple[str, float]] | None = None) -> dict:
    choice = {"index": 0, "finish_reason": "length", "message": {"role": "assistant", "content": content}}
    if top is not None:
        entries = [{"token": t, "logprob": lp, "bytes": None} for t, lp in top]
        choice["logprobs"] = {"content": [{**entries[0], "top_logprobs": entries}]}
    return {"id": "c", "object": "chat.completion", "created": 0, "model": "m", "choices": [choice]}


def error(status: int, message: str) -> tuple[int, dict]:
    return status, {"error": {"message": message, "type": "error", "code": status}}


def test_transient_failures_are_retried_with_exponential_backoff(scripted):
    server = scripted(
        [
            error(500, "busy"),
            error(503, "loading"),
            (200, completion("The", [("The", -0.5), (" yes", -1.0), ("No", -3.0)])),
        ]
    )
    waits: list[float] = []
    model = OpenAIModel(server.url, "m", retries=3, backoff=0.25, sleep=waits.append)
    answer, p_yes = model.yes_no(PROMPT)
    assert waits == [0.25, 0.5]
    assert len(server.requests) == 3
    body = server.requests[-1]["body"]
    assert body["max_tokens"] == 1 and body["logprobs"] is True and body["top_logprobs"] >= 2
    assert answer == "Yes" and p_yes == pytest.approx(1 / (1 + 2.718281828**-2.0), abs=1e-6)


def test_persistent_server_errors_end_in_a_one_line_model_error(scripted):
    server = scripted([error(500, "out of memory")])
    model = OpenAIModel(server.url, "m", retries=2, backoff=0.0, sleep=lambda s: None)
    with pytest.raises(ModelError) as caught:
        model.generate("hi", 4)
    assert "after 3 tries" in str(caught.value) and "HTTP 500" in str(caught.value) and "\n" not in str(caught.value)


def test_an_unreachable_server_is_a_one_line_model_error():
    url = f"http://127.0.0.1:{_free_port()}/v1"
    waits: list[float] = []
    with pytest.raises(ModelError) as caught:
        OpenAIModel(url, "m", timeout=2, retries=2, backoff=0.1, sleep=waits.append).yes_no(PROMPT)
    message = str(caught.value)
    assert f"cannot reach the OpenAI-compatible server at {url} after 3 tries" in message and "\n" not in message
    assert waits == [0.1, 0.2]


def test_without_logprobs_the_answer_is_parsed_strictly(scripted):
    server = scripted([(200, completion("No.")), (200, completion(" yes"))])
    model = OpenAIModel(server.url, "m", retries=0)
    assert model.yes_no(PROMPT) == ("No", 0.0)
    assert model.yes_no(PROMPT) == ("Yes", 1.0)


def test_an_answer_that_is_neither_yes_nor_no_names_the_model_and_the_answer(scripted):
    server = scripted([(200, completion("Maybe", [("Maybe", -0.1), ("Perhaps", -2.0)]))])
    with pytest.raises(ModelError) as caught:
        OpenAIModel(server.url, "tiny-model", retries=0).yes_no(PROMPT)
    assert "tiny-model" in str(caught.value) and "'Maybe'" in str(caught.value)


def test_the_api_key_is_sent_but_never_shown(scripted, monkeypatch, caplog):
    key = "sk-test-5ecret-d0-not-print"
    monkeypatch.setenv("OPENAI_API_KEY", key)
    server = scripted([error(401, f"Incorrect API key provided: {key}")])
    caplog.set_level(logging.DEBUG)
    with pytest.raises(ModelError) as caught:
        OpenAIModel(server.url, "m", retries=0).generate("hi", 4)
    assert server.requests[0]["auth"] == f"Bearer {key}"
    assert key not in str(caught.value) and "***" in str(caught.value) and "OPENAI_API_KEY" in str(caught.value)
    assert key not in caplog.text
