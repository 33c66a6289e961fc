"""Where a benchmark row came from: the scenario, the code, the packages, the machine.

Every row of ``results.jsonl`` carries a ``provenance`` block, so a results folder
never silently mixes runs that are not comparable: the benchmark refuses to append
rows whose provenance differs from the rows already there (:func:`differences`), and the
report shows it at the top.

Compared: the scenario (its SHA-256 over every parameter a pair does not set from its
episode, and the parameters that differ from the method's preset, by name), the code
(git commit and a hash of uncommitted changes to the package) and the package versions.
Not compared: the machine (a resumed run or a Ray worker may be another one) and the
scenario file's path (the same parameters from another file are the same run).

Rows written before rows carried provenance may get it afterwards from a folder file,
``OUT/provenance.json`` (:func:`load_folder_provenance`): a ``provenance`` block of the
same shape, holding only what is known (unknown fields null, never guessed), the
``equivalent_settings``, the closest today's code comes to that run (scenario keys,
flattened, as ``settings`` names them) and ``notes``. The report reads it for rows
without their own block; the rows themselves are never rewritten.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
import socket
import subprocess
import sys
from functools import lru_cache
from importlib import metadata
from pathlib import Path

# Versions that change results: the simulator, the numerics, and the package itself.
PACKAGES = ("clue_drake", "drake", "numpy", "scipy", "opencv-python-headless", "open3d-cpu",
            "ortools", "scikit-fmm", "scikit-image", "shapely", "procthor")


def _flatten(value, prefix: str = "") -> dict:
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            out.update(_flatten(v, f"{prefix}{k}."))
        return out
    return {prefix[:-1]: value}


def _scenario_fields(scenario) -> dict:
    # json round trip: tuples become lists, enums and paths strings, as a row stores them.
    return json.loads(json.dumps(_flatten(dataclasses.asdict(scenario)), default=str))


def scenario_provenance(method: str, scenario_path: str | None) -> dict:
    """The scenario part of ``method``'s provenance: hash and non-default settings of
    the scenario every pair of ``method`` starts from (the episode's house, target,
    start and seed left out: they are the row's own)."""
    from clue_drake.eval.episodes import EpisodeSpec
    from clue_drake.sim.episode import episode_scenario
    from clue_drake.sim.scenario import load_scenario, preset_scenario

    base = load_scenario(scenario_path, method=method) if scenario_path else preset_scenario(method)
    neutral = EpisodeSpec(episode_id="", house_seed=0, target="", start=[0.0, 0.0, 0.0],
                          seed=0, start_distance=0.0, collision=base.base.collision)
    # The name is a label: the same parameters under another name are the same run.
    fields = _scenario_fields(episode_scenario(neutral, method, scenario_path))
    fields.pop("name")
    # The world side is the simulator in every benchmark row: its (robot) fields are
    # left out, so the hash of a scenario is what it was before they existed.
    fields = {k: v for k, v in fields.items() if not k.startswith("world.")}
    default = _scenario_fields(episode_scenario(
        dataclasses.replace(neutral, collision=preset_scenario(method).base.collision), method, None))
    canonical = json.dumps(fields, sort_keys=True)
    return {"scenario_sha256": hashlib.sha256(canonical.encode()).hexdigest(),
            "scenario_file": str(scenario_path) if scenario_path else None,
            "settings": {k: v for k, v in sorted(fields.items()) if default.get(k) != v}}


def _git(*args: str) -> str | None:
    root = Path(__file__).resolve().parents[2]
    try:
        done = subprocess.run(["git", "-C", str(root), *args], capture_output=True,
                              text=True, timeout=20, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout


@lru_cache(maxsize=1)
def code_provenance() -> dict:
    """Git commit of the checkout the package runs from, and whether (and how) its
    ``clue_drake/`` differs from that commit; "unknown" outside a git checkout (an
    installed wheel). Only tracked files of the package count: a results folder or a
    notebook edited in the checkout does not make the code dirty."""
    commit = _git("rev-parse", "HEAD")
    if commit is None:
        return {"commit": "unknown", "dirty": None}
    diff = _git("diff", "HEAD", "--", "clue_drake") or ""
    return {"commit": commit.strip(),
            "dirty": hashlib.sha256(diff.encode()).hexdigest()[:12] if diff else False}


@lru_cache(maxsize=1)
def package_provenance() -> dict:
    versions = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def machine_provenance() -> dict:
    return {"host": socket.gethostname(), "platform": platform.platform(),
            "cpus": os.cpu_count(), "python": sys.executable}


def run_provenance(method: str, scenario_path: str | None) -> dict:
    """The ``provenance`` block of every row a benchmark writes for ``method``."""
    return {**scenario_provenance(method, scenario_path), "code": code_provenance(),
            "packages": package_provenance(), "machine": machine_provenance()}


FOLDER_FILE = "provenance.json"
_BLOCK_FIELDS = ("scenario_sha256", "scenario_file", "settings", "code", "packages", "machine")


def load_folder_provenance(out_dir) -> dict | None:
    """``OUT/provenance.json`` checked (see the module docstring), or None without one."""
    path = Path(out_dir) / FOLDER_FILE
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as e:
        raise ValueError(f"{path}: cannot read folder provenance: {e}") from e
    expected = {"provenance": dict, "equivalent_settings": dict, "notes": list}
    if not isinstance(data, dict) or set(data) != set(expected):
        raise ValueError(f"{path}: expected exactly the fields {sorted(expected)}")
    for name, kind in expected.items():
        if not isinstance(data[name], kind):
            raise ValueError(f"{path}: {name}: expected a JSON {'object' if kind is dict else 'list'}")
    block = data["provenance"]
    if set(block) != set(_BLOCK_FIELDS):
        raise ValueError(f"{path}: provenance: expected exactly the fields {sorted(_BLOCK_FIELDS)} "
                         "(null where unknown)")
    for name in ("settings", "code", "packages"):
        if block[name] is not None and not isinstance(block[name], dict):
            raise ValueError(f"{path}: provenance.{name}: expected an object or null")
    if not all(isinstance(n, str) for n in data["notes"]):
        raise ValueError(f"{path}: notes: expected a list of strings")
    return data


def differences(old: dict | None, new: dict) -> list[str]:
    """What differs between two provenance blocks, by name (``settings.max_steps: 15 ->
    10``); empty when they are comparable. ``old`` None: a row without provenance."""
    if old is None:
        return ["provenance: the row has none (written before rows carried it)"]
    out = []
    for part in ("settings", "code", "packages"):
        a, b = old.get(part) or {}, new.get(part) or {}
        out += [f"{part}.{k}: {a.get(k, '(default)')!r} -> {b.get(k, '(default)')!r}"
                for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
    if not out and old.get("scenario_sha256") != new.get("scenario_sha256"):
        # Same non-default settings, other parameters: the presets' defaults changed.
        out.append(f"scenario_sha256: {str(old.get('scenario_sha256'))[:12]} -> "
                   f"{new['scenario_sha256'][:12]} (the method's default parameters)")
    return out


def report_lines(rows: list[dict], folder: dict | None = None) -> list[str]:
    """The report's provenance section: one table line per distinct run the rows came
    from (by everything :func:`differences` compares), with a warning when there are
    several. Rows without a block take the ``folder`` provenance (marked so), if any."""
    runs: dict[str, dict] = {}
    for r in rows:
        p = r.get("provenance") or (folder or {}).get("provenance") or {}
        key = json.dumps({k: p.get(k) for k in ("settings", "code", "packages")}
                         | {"sha": p.get("scenario_sha256"), "method": r["method"]},
                         sort_keys=True)
        run = runs.setdefault(key, {"p": p, "method": r["method"], "n": 0, "hosts": set()})
        run["n"] += 1
        run["hosts"].add((p.get("machine") or {}).get("host", "?"))
    lines = ["## Provenance", "",
             "| method | rows | scenario (sha256) | settings other than the preset's | commit "
             "| uncommitted changes | machines |", "|---|---|---|---|---|---|---|"]
    for run in sorted(runs.values(), key=lambda run: (run["method"] != "clue", run["method"])):
        p = run["p"]
        if not p:
            lines.append(f"| {run['method']} | {run['n']} | unknown (rows without provenance) "
                         "| | | | |")
            continue
        code = p.get("code") or {}
        settings = ", ".join(f"{k}={v}" for k, v in (p.get("settings") or {}).items()) or "none"
        dirty = {False: "none", None: "unknown"}.get(code.get("dirty"), code.get("dirty"))
        sha = str(p.get("scenario_sha256"))[:12] if p.get("scenario_sha256") else "unknown"
        hosts = ", ".join(sorted(run["hosts"])) if p.get("machine") else "unknown"
        lines.append(f"| {run['method']} | {run['n']} | {p.get('scenario_file') or 'preset'} "
                     f"({sha}) | {settings} | {str(code.get('commit'))[:12]} | {dirty} | {hosts} |")
    packages = {json.dumps((r.get("provenance") or (folder or {}).get("provenance") or {}).get("packages"),
                           sort_keys=True) for r in rows}
    lines.append("")
    for text in sorted(packages):
        versions = json.loads(text)
        if versions:
            lines.append("Packages: " + ", ".join(f"{k} {'unknown' if v is None else v}"
                                                  for k, v in versions.items()) + ".")
    if folder and any(not r.get("provenance") for r in rows):
        lines += ["", f"Rows without their own provenance take the folder's ({FOLDER_FILE}), "
                  "recorded after the run; the closest settings of today's code (its notes say what they cannot undo): "
                  + (", ".join(f"{k}={v}" for k, v in folder["equivalent_settings"].items()) or "nothing")
                  + "."]
        lines += [f"- {note}" for note in folder["notes"]]
    methods = [run["method"] for run in runs.values()]
    if len(methods) > len(set(methods)):
        lines += ["", "**Warning: rows of one method come from different runs (table above); "
                  "its figures below mix them.**"]
    return lines + [""]
