"""The knowledge file: the offline LLM answers of paper §III-D/E, and the entropy
weights derived from them (eqs. 7 and 9).

File format (JSON, ``clue_drake/data/knowledge.json`` ships with the package)::

    {"format": "clue-drake-knowledge", "version": 1,
     "rooms": [...ROOM_TYPES, in order...],
     "prompt_templates": {"clue-v1": "...$object..."},
     "entries": {"toilet": {"p_room": {"bathroom": 0.97, ...},
                            "contextual_room": "bathroom",
                            "contextual_objects": {"sink": 0.9, ...},
                            "prompt": {"template": "clue-v1", "object": "toilet"},
                            "model": "..."}, ...}}

An entry's ``prompt`` is either the exact prompt text or a reference to a stored
template and the object it was filled with. ``rooms`` must equal ``ROOM_TYPES``:
H is normalised by log n over exactly that set. Every error names the file, the
entry and the field.
"""

from __future__ import annotations

import dataclasses
import json
from importlib import resources
from pathlib import Path

from clue_drake.core.entropy import normalized_entropy
from clue_drake.knowledge import open_vocab, prompts
from clue_drake.knowledge.rooms import ROOM_TYPES
from clue_drake.knowledge.schema import (
    KnowledgeSchemaError,
    TargetKnowledge,
    check_fields,
    is_valid_name,
)
from clue_drake.util.io import atomic_write_text

FORMAT = "clue-drake-knowledge"
VERSION = 1
ENTRY_FIELDS = ("p_room", "contextual_room", "contextual_objects", "prompt", "model")


def default_path() -> Path:
    """The knowledge file shipped with the package."""
    return Path(str(resources.files("clue_drake") / "data" / "knowledge.json"))


class KnowledgeFileError(ValueError):
    """A knowledge file that cannot be read or breaks the format outside an entry."""


class KnowledgeBase:
    """The known targets' :class:`TargetKnowledge`, looked up by name.

    ``target(name)`` answers for known categories directly and resolves other names
    (open vocabulary) through :mod:`clue_drake.knowledge.open_vocab`, marking the
    answer as estimated. ``templates`` maps template ids to stored prompt templates,
    so :meth:`save` can write prompts by reference.
    """

    def __init__(self, entries: dict[str, TargetKnowledge], *, templates: dict[str, str] | None = None,
                 source: str = "knowledge"):
        for name, k in entries.items():
            if k.name != name:
                raise KnowledgeSchemaError(source, name, "(name)", f"entry holds knowledge named {k.name!r}")
            k.validate(source=source)
        self._entries = dict(sorted(entries.items()))
        self.templates = dict(templates or {})
        self.source = source
        self._resolved: dict[str, open_vocab.Match] = {}

    # -- files -------------------------------------------------------------------

    @classmethod
    def load(cls, path=None) -> KnowledgeBase:
        """Read and validate a knowledge file (default: the shipped one)."""
        path = Path(path) if path is not None else default_path()
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise FileNotFoundError(f"knowledge file not found: {path}") from None
        except (OSError, UnicodeDecodeError) as e:
            raise KnowledgeFileError(f"{path}: cannot read: {e}") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise KnowledgeFileError(f"{path}: not valid JSON (line {e.lineno}, column {e.colno}: {e.msg})") from None
        return cls.from_json(data, source=str(path))

    @classmethod
    def from_json(cls, data, *, source: str = "knowledge") -> KnowledgeBase:
        if not isinstance(data, dict):
            raise KnowledgeFileError(f"{source}: expected a JSON object at the top level")
        if data.get("format") != FORMAT:
            raise KnowledgeFileError(f"{source}: field 'format' is {data.get('format')!r}, expected {FORMAT!r}")
        if data.get("version") != VERSION:
            raise KnowledgeFileError(f"{source}: field 'version' is {data.get('version')!r}, expected {VERSION}")
        if data.get("rooms") != list(ROOM_TYPES):
            raise KnowledgeFileError(
                f"{source}: field 'rooms' is {data.get('rooms')!r}, expected the predefined room set "
                f"{list(ROOM_TYPES)} in that order (H is normalised over it)")
        templates = data.get("prompt_templates", {})
        if not isinstance(templates, dict) or not all(isinstance(t, str) for t in templates.values()):
            raise KnowledgeFileError(f"{source}: field 'prompt_templates' must map template ids to strings")
        for tid, template in templates.items():
            try:
                prompts.fill(template, "x")
            except (KeyError, ValueError) as e:
                raise KnowledgeFileError(f"{source}: field 'prompt_templates.{tid}': not a template with only "
                                         f"an $object placeholder ({e})") from None
        entries = data.get("entries")
        if not isinstance(entries, dict) or not entries:
            raise KnowledgeFileError(f"{source}: field 'entries' must be a non-empty JSON object")
        parsed = {name: _parse_entry(name, raw, templates, source) for name, raw in entries.items()}
        return cls(parsed, templates=templates, source=source)

    def to_json(self) -> dict:
        """The file's JSON data; prompts that fill a stored template are written as
        references to it."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "rooms": list(ROOM_TYPES),
            "prompt_templates": self.templates,
            "entries": {name: self._entry_json(k) for name, k in self._entries.items()},
        }

    def save(self, path) -> None:
        """Write the file with one line per top-level field and per entry field, so a
        person can read and diff it."""
        data = self.to_json()
        entries = data.pop("entries")
        head = ",\n".join(f" {json.dumps(k)}: {json.dumps(v)}" for k, v in data.items())
        body = ",\n".join(
            f"  {json.dumps(name)}: {{\n"
            + ",\n".join(f"   {json.dumps(f)}: {json.dumps(v)}" for f, v in e.items()) + "\n  }"
            for name, e in entries.items())
        atomic_write_text(path, f"{{\n{head},\n \"entries\": {{\n{body}\n }}\n}}\n")

    def _entry_json(self, k: TargetKnowledge) -> dict:
        prompt: str | dict = k.prompt
        for tid, template in self.templates.items():
            if k.prompt == prompts.fill(template, k.name):
                prompt = {"template": tid, "object": k.name}
                break
        return {**k.to_answer(), "prompt": prompt, "model": k.model}

    # -- queries -----------------------------------------------------------------

    @property
    def categories(self) -> tuple[str, ...]:
        """The known target names, sorted."""
        return tuple(self._entries)

    def __contains__(self, name) -> bool:
        return name in self._entries

    def __len__(self) -> int:
        return len(self._entries)

    def entry(self, name: str) -> TargetKnowledge:
        """The stored entry of a known category (no open-vocabulary resolution)."""
        if name not in self._entries:
            raise KeyError(f"{self.source}: no entry {name!r}")
        return _copy(self._entries[name])

    def match(self, name: str, *, accept_estimate: bool = False) -> open_vocab.Match:
        """How ``name`` maps onto a known category (exact after folding case, '_' and
        '-'; else synonym or nearest embedding); :class:`open_vocab.OpenVocabError`
        when nothing fits, or when only an estimate fits and ``accept_estimate`` is not
        given. Resolutions are cached, so an accepted estimate stays accepted."""
        query = open_vocab.normalize(name)
        if query not in self._resolved:
            self._resolved[query] = open_vocab.resolve(query, self.categories,
                                                       accept_estimate=accept_estimate)
        return self._resolved[query]

    def target(self, name: str) -> TargetKnowledge:
        """Knowledge for ``name``: the stored entry of a known category, else the
        matched category's entry under the asked name with ``estimated_from`` set."""
        m = self.match(name)
        k = self.entry(m.category)
        return k if m.method == "exact" else dataclasses.replace(k, name=m.query, estimated_from=m.category)

    def entropy(self, name: str) -> float:
        """H(target), eq. (7), over the predefined room set."""
        return normalized_entropy(self.target(name).p_room_vector())

    def weights(self, name: str) -> tuple[float, float]:
        """(w_room, w_object) = (1 - H, H), eq. (9)."""
        h = self.entropy(name)
        return 1.0 - h, h


def _copy(k: TargetKnowledge) -> TargetKnowledge:
    return dataclasses.replace(k, p_room=dict(k.p_room), contextual_objects=dict(k.contextual_objects))


def _parse_entry(name, raw, templates: dict[str, str], source: str) -> TargetKnowledge:
    if not is_valid_name(name):
        raise KnowledgeSchemaError(source, str(name), "(name)", f"{name!r} is not a lower-case name with single spaces")
    check_fields(raw, ENTRY_FIELDS, source=source, name=name)
    if not isinstance(raw["model"], str) or not raw["model"].strip():
        raise KnowledgeSchemaError(source, name, "model", "must name the model that answered")
    answer = {f: raw[f] for f in ("p_room", "contextual_room", "contextual_objects")}
    return TargetKnowledge.from_answer(
        name, answer, source=source, prompt=_prompt_text(name, raw["prompt"], templates, source),
        model=raw["model"])


def _prompt_text(name: str, prompt, templates: dict[str, str], source: str) -> str:
    if isinstance(prompt, str) and prompt.strip():
        return prompt
    if isinstance(prompt, dict) and set(prompt) == {"template", "object"}:
        if prompt["template"] not in templates:
            known = ", ".join(templates) or "none"
            raise KnowledgeSchemaError(source, name, "prompt.template",
                                       f"unknown template {prompt['template']!r} (file has: {known})")
        if not isinstance(prompt["object"], str) or not prompt["object"]:
            raise KnowledgeSchemaError(source, name, "prompt.object",
                                       f"expected an object name, got {prompt['object']!r}")
        return prompts.fill(templates[prompt["template"]], prompt["object"])
    raise KnowledgeSchemaError(source, name, "prompt",
                               "expected the prompt text or {\"template\": ID, \"object\": NAME}")
