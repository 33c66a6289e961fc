"""``clue-drake knowledge build|show|list``: the offline commonsense of paper §III-D/E.

``build`` asks an OpenAI-compatible LLM the paper's queries and writes a knowledge
file; ``show`` prints one target's P(room | target), H (eq. 7), the weights of eq. (9)
and its contextual room and objects; ``list`` prints every known category with its H.
"""

from __future__ import annotations

import json

from clue_drake.knowledge.build import API_KEY_ENV_VARS, BuildConfig, build
from clue_drake.knowledge.loader import KnowledgeBase, default_path
from clue_drake.knowledge.rooms import ROOM_TYPES
from clue_drake.util.args import float_at_least, int_at_least


def register(sub):
    p = sub.add_parser("knowledge", help="offline LLM commonsense: build, show, list")
    ksub = p.add_subparsers(dest="knowledge", metavar="ACTION", required=True)

    b = ksub.add_parser("build", help="ask an OpenAI-compatible LLM the paper's queries, write a knowledge file",
                        description="Ask each object's prompt at an OpenAI-compatible chat endpoint and write "
                                    "the answers as a knowledge file. The API key is read only from the "
                                    f"environment ({' or '.join(API_KEY_ENV_VARS)}, or --api-key-env); "
                                    "answers are cached so an interrupted build resumes.")
    b.add_argument("--endpoint", required=True, help="server URL, e.g. http://localhost:8000/v1 (/v1 optional)")
    b.add_argument("--model", required=True, help="model name the server knows")
    b.add_argument("--objects", nargs="+", help="object names (default: every category of the shipped file)")
    b.add_argument("--out", required=True, help="knowledge file to write")
    b.add_argument("--cache", help="JSON-lines answer cache (default: OUT.cache.jsonl)")
    b.add_argument("--attempts", type=int_at_least(1), default=3,
                   help="tries per object before giving up (default 3)")
    b.add_argument("--timeout", type=float_at_least(0.0, inclusive=False), default=120.0,
                   help="seconds per HTTP request (default 120)")
    b.add_argument("--api-key-env", help="name of the environment variable holding the API key")
    b.set_defaults(func=_build)

    s = ksub.add_parser("show", help="one target's knowledge, entropy and weights")
    s.add_argument("target", help="target name; unknown names resolve by synonym or text embedding")
    s.add_argument("--file", help=f"knowledge file (default: {default_path().name} shipped with the package)")
    s.add_argument("--json", action="store_true", help="print JSON")
    s.add_argument("--accept-estimate", action="store_true",
                   help="show an open-vocabulary name even when its match is only an estimate")
    s.set_defaults(func=_show)

    ls = ksub.add_parser("list", help="every known category with H and its contextual room")
    ls.add_argument("--file", help="knowledge file (default: the shipped one)")
    ls.add_argument("--json", action="store_true", help="print JSON")
    ls.set_defaults(func=_list)


def _build(args) -> int:
    objects = args.objects or KnowledgeBase.load().categories
    config = BuildConfig(endpoint=args.endpoint, model=args.model, attempts=args.attempts, timeout_s=args.timeout,
                         api_key_env=args.api_key_env)
    build(objects, config=config, out=args.out, cache=args.cache)
    return 0


def summary(kb: KnowledgeBase, target: str) -> dict:
    """What ``show --json`` prints for ``target``."""
    k, m = kb.target(target), kb.match(target)
    w_room, w_object = kb.weights(target)
    return {
        "target": k.name,
        "category": k.category,
        "estimated": bool(k.estimated_from),
        "resolved_by": m.method,
        "similarity": m.score,
        "p_room": {r: k.p_room[r] for r in ROOM_TYPES},
        "H": kb.entropy(target),
        "w_room": w_room,
        "w_object": w_object,
        "contextual_room": k.contextual_room,
        "contextual_objects": dict(sorted(k.contextual_objects.items(), key=lambda kv: -kv[1])),
        "model": k.model,
    }


def _show(args) -> int:
    kb = KnowledgeBase.load(args.file)
    kb.match(args.target, accept_estimate=args.accept_estimate)
    s = summary(kb, args.target)
    if args.json:
        print(json.dumps(s, indent=1))
        return 0
    note = (f" (estimated from '{s['category']}' by {s['resolved_by']}, similarity {s['similarity']:.2f})"
            if s["estimated"] else "")
    print(f"{s['target']}{note}")
    print(f"  H = {s['H']:.3f}   w_room = {s['w_room']:.3f}   w_object = {s['w_object']:.3f}")
    print(f"  contextual room: {s['contextual_room']}")
    for room, p in sorted(s["p_room"].items(), key=lambda kv: -kv[1]):
        if p > 0:
            print(f"    P({room}) = {p:.3f}")
    print("  contextual objects: " + ", ".join(f"{o} {c:.2f}" for o, c in s["contextual_objects"].items()))
    print(f"  answered by: {s['model']}")
    return 0


def _list(args) -> int:
    kb = KnowledgeBase.load(args.file)
    rows = sorted((kb.entropy(c), c, kb.entry(c).contextual_room) for c in kb.categories)
    if args.json:
        print(json.dumps([{"category": c, "H": h, "contextual_room": r} for h, c, r in rows], indent=1))
    else:
        for h, c, r in rows:
            print(f"{h:6.3f}  {c:18s} {r}")
    return 0
