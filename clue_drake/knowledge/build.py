"""Build a knowledge file by asking an LLM the paper's offline queries (§III-D/E).

``clue-drake knowledge build`` sends, for each object in turn, the prompt of
:mod:`clue_drake.knowledge.prompts` to any OpenAI-compatible chat endpoint (vLLM,
Ollama, llama.cpp server, or a hosted API) and writes the answers as a knowledge file.

- ``POST {endpoint}/chat/completions`` (``/v1`` is added when the endpoint lacks it),
  temperature 0, standard library HTTP only.
- Each answer is checked strictly (:func:`parse_answer`: one JSON object, the schema
  of :class:`TargetKnowledge`); an invalid answer is sent back with the reason and
  asked again, transient HTTP failures are retried with exponential back-off, both
  within ``attempts`` tries per object; then the build stops with a clear error.
- Every valid answer is appended at once to a JSON-lines cache, keyed by object,
  model and the prompt's SHA-256, so an interrupted build resumes where it stopped.
- The API key is read only from the environment (``CLUE_DRAKE_API_KEY``, then
  ``OPENAI_API_KEY``, or the variable named by ``api_key_env``), sent only in the
  Authorization header, redacted from error messages and never written to a file.

This is the only code in clue_drake that opens a network connection, and only when a
user runs the build.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
import urllib.error
import urllib.request
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from clue_drake.knowledge import prompts
from clue_drake.knowledge.loader import KnowledgeBase
from clue_drake.knowledge.open_vocab import normalize
from clue_drake.knowledge.rooms import ROOM_TYPES
from clue_drake.knowledge.schema import TargetKnowledge, is_valid_name
from clue_drake.util.io import atomic_append_line

API_KEY_ENV_VARS = ("CLUE_DRAKE_API_KEY", "OPENAI_API_KEY")
# An LLM's probabilities often sum to 0.99 or 1.01 from rounding; within this they are
# renormalised, beyond it the answer is rejected and asked again.
ANSWER_SUM_TOL = 0.02


class KnowledgeBuildError(ValueError):
    """The build cannot go on: a server refusal, or no valid answer within the retries."""


class InvalidAnswer(ValueError):
    """An LLM reply that is not a valid answer; the message says why."""


class _Transient(Exception):
    """A failure worth retrying unchanged: 429, 5xx, timeout, refused connection."""


@dataclass
class BuildConfig:
    """How to reach the LLM. ``attempts`` bounds the tries per object (invalid answers
    and transient failures together); back-off starts at ``retry_delay_s`` and doubles."""

    endpoint: str
    model: str
    attempts: int = 3
    timeout_s: float = 120.0
    retry_delay_s: float = 1.0
    api_key_env: str | None = None

    def __post_init__(self):
        if not self.endpoint.startswith(("http://", "https://")):
            raise KnowledgeBuildError(f"--endpoint must be an http:// or https:// URL, got {self.endpoint!r}")
        if not self.model.strip():
            raise KnowledgeBuildError("--model must name the model to ask")
        if self.attempts < 1:
            raise KnowledgeBuildError(f"--attempts must be >= 1, got {self.attempts}")


def chat_url(endpoint: str) -> str:
    """``http://host:8000`` and ``http://host:8000/v1`` -> ``http://host:8000/v1/chat/completions``."""
    url = endpoint.rstrip("/")
    if url.endswith("/chat/completions"):
        return url
    if not url.endswith("/v1"):
        url += "/v1"
    return url + "/chat/completions"


def api_key_from_env(env_var: str | None = None) -> str | None:
    """The API key from ``env_var``, or the first of :data:`API_KEY_ENV_VARS` set."""
    for name in (env_var,) if env_var else API_KEY_ENV_VARS:
        value = os.environ.get(name, "").strip()
        if value:
            return value
    return None


def prompt_sha256(prompt: str) -> str:
    return hashlib.sha256(prompt.encode()).hexdigest()


def parse_answer(name: str, content: str, *, source: str = "LLM answer") -> TargetKnowledge:
    """Check one reply strictly and return its knowledge (prompt and model unset).

    Accepted: one JSON object, optionally inside a single Markdown code fence, with
    exactly the fields p_room, contextual_room, contextual_objects. Rooms left out get
    P = 0; a sum within :data:`ANSWER_SUM_TOL` of 1 is renormalised; names are folded
    to lower case. Anything else raises :class:`InvalidAnswer`.
    """
    text = content.strip()
    if text.startswith("```") and text.endswith("```") and text.count("```") == 2:
        text = text[3:-3]
        text = text[4:] if text.startswith("json") else text
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as e:
        raise InvalidAnswer(f"not a JSON object ({e.msg} at line {e.lineno}, column {e.colno})") from None
    if not isinstance(raw, dict):
        raise InvalidAnswer(f"expected a JSON object, got {type(raw).__name__}")
    if not isinstance(raw.get("p_room"), dict):
        raise InvalidAnswer("field 'p_room' must be an object mapping room types to probabilities")
    if not isinstance(raw.get("contextual_objects"), dict):
        raise InvalidAnswer("field 'contextual_objects' must be an object mapping object names to correlations")
    p_room = {normalize(str(r)): v for r, v in raw["p_room"].items()}
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v >= 0
           for v in p_room.values()):
        total = math.fsum(p_room.values())
        if abs(total - 1.0) > ANSWER_SUM_TOL:
            raise InvalidAnswer(f"field 'p_room': probabilities sum to {total:.4f}, not 1")
        # Rooms left out are 0; unknown rooms stay for the schema check to name.
        p_room = {**dict.fromkeys(ROOM_TYPES, 0.0), **{r: v / total for r, v in p_room.items()}}
    answer = {**{f: raw[f] for f in raw if f not in ("p_room", "contextual_objects")},
              "p_room": p_room,
              "contextual_objects": {normalize(str(o)): c for o, c in raw["contextual_objects"].items()}}
    if isinstance(answer.get("contextual_room"), str):
        answer["contextual_room"] = normalize(answer["contextual_room"])
    try:
        return TargetKnowledge.from_answer(name, answer, source=source)
    except ValueError as e:
        raise InvalidAnswer(str(e)) from None


class ChatClient:
    """One OpenAI-compatible chat-completions endpoint."""

    def __init__(self, config: BuildConfig, *, api_key: str | None):
        self.url = chat_url(config.endpoint)
        self.model = config.model
        self.timeout_s = config.timeout_s
        self._api_key = api_key

    def redact(self, text: str) -> str:
        return text.replace(self._api_key, "[API key]") if self._api_key else text

    def complete(self, messages: list[dict]) -> tuple[str, str]:
        """POST one request; return (reply content, model name the server reports)."""
        body = json.dumps({"model": self.model, "messages": messages, "temperature": 0}).encode()
        headers = {"Content-Type": "application/json", "Accept": "application/json"}
        if self._api_key:
            headers["Authorization"] = f"Bearer {self._api_key}"
        request = urllib.request.Request(self.url, data=body, headers=headers, method="POST")
        try:
            with urllib.request.urlopen(request, timeout=self.timeout_s) as response:
                payload = response.read()
        except urllib.error.HTTPError as e:
            detail = self.redact(e.read(300).decode(errors="replace"))
            if e.code == 429 or e.code >= 500:
                raise _Transient(f"HTTP {e.code} from {self.url}: {detail}") from None
            raise KnowledgeBuildError(f"{self.url} refused the request: HTTP {e.code}: {detail}") from None
        except (TimeoutError, urllib.error.URLError, ConnectionError) as e:
            raise _Transient(f"cannot reach {self.url}: {getattr(e, 'reason', e)}") from None
        try:
            data = json.loads(payload)
            content = data["choices"][0]["message"]["content"]
        except (ValueError, KeyError, IndexError, TypeError):
            raise InvalidAnswer(f"not an OpenAI chat-completions response: {payload[:200]!r}") from None
        if not isinstance(content, str):
            raise InvalidAnswer(f"reply content is {content!r}, not text")
        return content, str(data.get("model") or self.model)


def ask(client: ChatClient, name: str, prompt: str, *, attempts: int, retry_delay_s: float,
        log=None) -> tuple[TargetKnowledge, str]:
    """Ask for one object until a valid answer or ``attempts`` tries; return the
    knowledge (prompt and model filled in) and the raw reply."""
    messages = [{"role": "user", "content": prompt}]
    problem = ""
    for attempt in range(1, attempts + 1):
        if attempt > 1:
            time.sleep(retry_delay_s * 2 ** (attempt - 2))
        try:
            content, model = client.complete(messages)
        except (_Transient, InvalidAnswer) as e:
            problem = str(e)
        else:
            try:
                knowledge = parse_answer(name, content, source=f"{client.url} answer")
            except InvalidAnswer as e:
                problem = f"invalid answer: {e}"
                # Show the model its own mistake: at temperature 0 the same prompt alone
                # would most likely get the same answer.
                messages = [messages[0], {"role": "assistant", "content": content},
                            {"role": "user", "content": f"That answer is invalid: {e}. Reply again with only "
                                                        f"the corrected JSON object."}]
            else:
                knowledge.prompt, knowledge.model = prompt, model
                return knowledge, content
        if log:
            log(f"  {name}: attempt {attempt}/{attempts} failed: {problem}")
    raise KnowledgeBuildError(f"object {name!r}: no valid answer from {client.url} after {attempts} attempts; "
                              f"last problem: {problem}")


class AnswerCache:
    """Valid answers as JSON lines: {"object", "model", "prompt_sha256", "answer",
    "reply", "time"}; a record is reused only for the same object, model and prompt."""

    def __init__(self, path):
        self.path = Path(path)

    def load(self) -> dict[tuple[str, str, str], dict]:
        records = {}
        if not self.path.exists():
            return records
        for line in self.path.read_text().splitlines():
            try:
                r = json.loads(line)
                records[(r["object"], r["model"], r["prompt_sha256"])] = r
            except (ValueError, KeyError, TypeError):
                continue  # a line torn by a crash outside atomic_append_line: ask again
        return records

    def append(self, name: str, requested_model: str, knowledge: TargetKnowledge, reply: str) -> None:
        record = {"object": name, "model": requested_model, "prompt_sha256": prompt_sha256(knowledge.prompt),
                  "answered_by": knowledge.model, "answer": knowledge.to_answer(), "reply": reply,
                  "time": datetime.now(UTC).isoformat(timespec="seconds")}
        atomic_append_line(self.path, json.dumps(record))


def build(objects, *, config: BuildConfig, out, cache=None, log=None) -> KnowledgeBase:
    """Ask for every object (reusing cached answers), write the knowledge file ``out``
    and return it. ``cache`` defaults to ``<out>.cache.jsonl``."""
    log = log or (lambda msg: print(msg, file=sys.stderr))
    names = list(dict.fromkeys(normalize(o) for o in objects))
    bad = [o for o in names if not is_valid_name(o)]
    if bad or not names:
        raise KnowledgeBuildError(f"--objects: need lower-case object names, got {bad or 'none'}")
    cache = AnswerCache(cache if cache is not None else f"{out}.cache.jsonl")
    cached = cache.load()
    client = ChatClient(config, api_key=api_key_from_env(config.api_key_env))
    template = prompts.template_text()
    entries = {}
    for i, name in enumerate(names, 1):
        prompt = prompts.fill(template, name)
        record = cached.get((name, config.model, prompt_sha256(prompt)))
        if record is not None:
            try:
                entries[name] = TargetKnowledge.from_answer(
                    name, record["answer"], source=str(cache.path), prompt=prompt,
                    model=record.get("answered_by") or config.model)
                log(f"[{i}/{len(names)}] {name}: cached")
                continue
            except ValueError as e:
                log(f"[{i}/{len(names)}] {name}: cached answer no longer valid ({e}); asking again")
        log(f"[{i}/{len(names)}] {name}: asking {config.model} at {client.url}")
        try:
            knowledge, reply = ask(client, name, prompt, attempts=config.attempts,
                                   retry_delay_s=config.retry_delay_s, log=log)
        except KnowledgeBuildError as e:
            raise KnowledgeBuildError(f"{e}. Answers so far ({len(entries)}) are cached in {cache.path}; "
                                      f"run the same command again to resume") from None
        cache.append(name, config.model, knowledge, reply)
        entries[name] = knowledge
    kb = KnowledgeBase(entries, templates={prompts.TEMPLATE_ID: template}, source=str(out))
    kb.save(out)
    log(f"wrote {len(entries)} entries to {out}")
    return kb

