"""The LLM build tool against a fake OpenAI-compatible server on loopback: strict
answer checks with bounded retries, the resumable cache, the API key kept secret."""

import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from clue_drake.cli import main
from clue_drake.knowledge import prompts
from clue_drake.knowledge.build import BuildConfig, InvalidAnswer, KnowledgeBuildError, build, chat_url, parse_answer
from clue_drake.knowledge.loader import KnowledgeBase
from clue_drake.knowledge.rooms import ROOM_TYPES

SECRET = "sk-test-Zq81-do-not-write"
TOILET = {"p_room": {"bathroom": 0.9, "bedroom": 0.05, "laundry room": 0.05}, "contextual_room": "bathroom",
          "contextual_objects": {"sink": 0.9, "bathtub": 0.7, "towel": 0.6}}
BED = {"p_room": {"bedroom": 0.8, "living room": 0.2}, "contextual_room": "bedroom",
       "contextual_objects": {"nightstand": 0.9, "dresser": 0.7, "pillow": 0.8}}
TV = {"p_room": {"living room": 0.6, "bedroom": 0.4}, "contextual_room": "living room",
      "contextual_objects": {"tv stand": 0.95, "couch": 0.8, "coffee table": 0.6}}


def chat(content, model="fake-llm-7b"):
    return 200, {"id": "x", "object": "chat.completion", "model": model,
                 "choices": [{"index": 0, "message": {"role": "assistant", "content": content}}]}


class FakeLLM:
    """A chat-completions server on 127.0.0.1 that answers from a script of
    (status, body) pairs, one per request, and records every request."""

    def __init__(self):
        self.script, self.requests = [], []
        fake = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                fake.requests.append({"path": self.path, "headers": dict(self.headers), "body": body})
                status, reply = fake.script.pop(0) if fake.script else (500, {"error": "script exhausted"})
                if reply == "echo-auth":  # a server that echoes the credential it rejects
                    reply = {"error": f"invalid key {self.headers.get('Authorization')}"}
                data = (reply if isinstance(reply, str) else json.dumps(reply)).encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def log_message(self, *args):
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_port}"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def llm():
    server = FakeLLM()
    yield server
    server.close()


@pytest.fixture
def key(monkeypatch):
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    monkeypatch.setenv("CLUE_DRAKE_API_KEY", SECRET)


def config(llm, **kw):
    return BuildConfig(endpoint=llm.url, model="fake-llm-7b", retry_delay_s=0.0, timeout_s=10.0, **kw)


def test_chat_url_with_or_without_v1():
    assert chat_url("http://h:8000") == "http://h:8000/v1/chat/completions"
    assert chat_url("http://h:8000/v1/") == "http://h:8000/v1/chat/completions"
    assert chat_url("https://api.x.com/v1/chat/completions") == "https://api.x.com/v1/chat/completions"


def test_parse_answer_is_strict_but_tolerates_fences_and_rounding():
    rounded = {**TOILET, "p_room": {"Bathroom": 0.9, "bedroom": 0.05, "garage": 0.04}}
    fenced = "```json\n" + json.dumps(rounded) + "\n```"
    k = parse_answer("toilet", fenced)
    assert list(k.p_room) == list(ROOM_TYPES)  # rooms left out are 0
    assert k.p_room["bathroom"] == pytest.approx(0.9 / 0.99) and k.p_room["kitchen"] == 0.0
    for bad, why in [
        ("Sure! The toilet is in the bathroom.", "not a JSON object"),
        (json.dumps({**TOILET, "p_room": {"bathroom": 1.7}}), "sum to 1.7000"),
        (json.dumps({**TOILET, "p_room": {"bathroom": 1.1, "garage": -0.1}}), "'p_room.bathroom'"),
        (json.dumps({**TOILET, "p_room": {"bathroom": 0.9, "attic": 0.1}}), "unknown room 'attic'"),
        (json.dumps({**TOILET, "contextual_objects": {"sink": 0.9, "towel": 0.0, "mirror": 0.5}}),
         "'contextual_objects.towel'"),
        (json.dumps({**TOILET, "reasoning": "..."}), "unexpected field"),
        (json.dumps([TOILET]), "expected a JSON object"),
    ]:
        with pytest.raises(InvalidAnswer, match=why):
            parse_answer("toilet", bad)


def test_retries_garbage_and_bad_probabilities_then_accepts(llm, key, tmp_path):
    llm.script = [chat("Sure! Here you go: the toilet is in the bathroom."),
                  chat(json.dumps({**TOILET, "p_room": {"bathroom": 1.7}})),
                  chat(json.dumps(TOILET)),
                  chat(json.dumps(BED), model="fake-llm-7b-q4")]
    out, logs = tmp_path / "k.json", []
    kb = build(["toilet", "bed"], config=config(llm), out=out, log=logs.append)

    assert len(llm.requests) == 4
    first = llm.requests[0]
    assert first["path"] == "/v1/chat/completions"
    assert first["headers"]["Authorization"] == f"Bearer {SECRET}"
    assert first["body"]["temperature"] == 0 and first["body"]["model"] == "fake-llm-7b"
    assert first["body"]["messages"] == [{"role": "user", "content": prompts.render("toilet")}]
    # A retry shows the model its invalid reply and why it was rejected.
    retry = llm.requests[1]["body"]["messages"]
    assert [m["role"] for m in retry] == ["user", "assistant", "user"]
    assert "not a JSON object" in retry[2]["content"]
    assert "sum to 1.7000" in llm.requests[2]["body"]["messages"][2]["content"]

    again = KnowledgeBase.load(out)
    assert again.categories == kb.categories == ("bed", "toilet")
    t = again.entry("toilet")
    assert (t.p_room["bathroom"], t.p_room["laundry room"], t.p_room["garage"]) == (0.9, 0.05, 0.0)
    assert t.prompt == prompts.render("toilet") and t.model == "fake-llm-7b"
    assert again.entry("bed").model == "fake-llm-7b-q4"  # the model the server says answered
    cache = (tmp_path / "k.json.cache.jsonl").read_text().splitlines()
    assert [json.loads(line)["object"] for line in cache] == ["toilet", "bed"]
    for text in [out.read_text(), "\n".join(cache), "\n".join(logs)]:
        assert SECRET not in text


def test_gives_up_after_the_bounded_attempts(llm, key, tmp_path):
    llm.script = [chat("no JSON here")] * 5
    with pytest.raises(KnowledgeBuildError, match=r"object 'toilet': no valid answer .* after 2 attempts; "
                                                  r"last problem: invalid answer: not a JSON object.*resume"):
        build(["toilet"], config=config(llm, attempts=2), out=tmp_path / "k.json", log=lambda m: None)
    assert len(llm.requests) == 2
    assert not (tmp_path / "k.json").exists()


def test_interrupted_build_resumes_from_the_cache(llm, key, tmp_path):
    out = tmp_path / "k.json"
    llm.script = [chat(json.dumps(TOILET)), (503, {"error": "overloaded"}), (503, {"error": "overloaded"})]
    with pytest.raises(KnowledgeBuildError, match=r"'bed'.*HTTP 503.*Answers so far \(1\) are cached"):
        build(["toilet", "bed", "tv"], config=config(llm, attempts=2), out=out, log=lambda m: None)
    assert len(llm.requests) == 3

    llm.script, llm.requests = [chat(json.dumps(BED)), chat(json.dumps(TV))], []
    logs = []
    kb = build(["toilet", "bed", "tv"], config=config(llm, attempts=2), out=out, log=logs.append)
    asked = [r["body"]["messages"][0]["content"] for r in llm.requests]
    assert asked == [prompts.render("bed"), prompts.render("tv")]  # toilet came from the cache
    assert "[1/3] toilet: cached" in logs
    assert kb.categories == ("bed", "toilet", "tv")
    assert KnowledgeBase.load(out).entry("toilet").p_room["bathroom"] == 0.9


def test_a_refused_key_fails_at_once_and_is_redacted(llm, key, tmp_path):
    llm.script = [(401, "echo-auth")]
    with pytest.raises(KnowledgeBuildError) as info:
        build(["toilet"], config=config(llm), out=tmp_path / "k.json", log=lambda m: None)
    assert "HTTP 401" in str(info.value) and "[API key]" in str(info.value)
    assert SECRET not in str(info.value)
    assert len(llm.requests) == 1


def test_cli_build_with_key_from_a_named_variable(llm, monkeypatch, tmp_path, capsys):
    monkeypatch.delenv("CLUE_DRAKE_API_KEY", raising=False)
    monkeypatch.setenv("MY_LLM_KEY", SECRET)
    llm.script = [chat(json.dumps(TV)), chat(json.dumps(TOILET))]
    out = tmp_path / "k.json"
    assert main(["knowledge", "build", "--endpoint", llm.url + "/v1", "--model", "fake-llm-7b", "--objects",
                 "tv", "toilet", "--out", str(out), "--api-key-env", "MY_LLM_KEY"]) == 0
    assert llm.requests[0]["headers"]["Authorization"] == f"Bearer {SECRET}"
    assert KnowledgeBase.load(out).categories == ("toilet", "tv")
    assert SECRET not in out.read_text() + (tmp_path / "k.json.cache.jsonl").read_text()
    assert SECRET not in "".join(capsys.readouterr())


def test_cli_build_without_a_server_fails_with_one_line(monkeypatch, tmp_path, capsys):
    monkeypatch.delenv("CLUE_DRAKE_API_KEY", raising=False)
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    assert main(["knowledge", "build", "--endpoint", "ftp://nowhere", "--model", "m", "--objects", "tv",
                 "--out", str(tmp_path / "k.json")]) == 2
    assert "--endpoint must be an http:// or https:// URL, got 'ftp://nowhere'" in capsys.readouterr().err
