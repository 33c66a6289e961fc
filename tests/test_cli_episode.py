"""`clue-drake episode run` as a user calls it: JSON metrics, a recorded HTML replay,
clear errors for bad input."""

import base64
import json
import re
from pathlib import Path

import cv2
import numpy as np

from clue_drake.cli import main
from clue_drake.viz.recording import external_resources
from clue_drake.world.house import house_file_sha256

REPO = Path(__file__).resolve().parents[1]
SCENARIO = str(REPO / "diagrams" / "clue.yaml")
TWO_ROOMS = str(REPO / "clue_drake" / "data" / "houses" / "two_rooms.json")


def test_episode_run_prints_json_and_records_a_self_contained_replay(tmp_path, capsys):
    html = tmp_path / "episode.html"
    assert main(["episode", "run", "--scenario", SCENARIO, "--house", TWO_ROOMS,
                 "--scenario-text", "{method: vlfm, max_steps: 30}",
                 "--target", "sofa", "--seed", "2", "--max-steps", "12", "--json",
                 "--record", str(html)]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["method"] == "vlfm"  # from the scenario text; the flags override it
    assert result["target"] == "sofa" and result["target_category"] == "couch"
    assert result["target_estimated"] is True  # open vocabulary, resolved to couch
    assert result["steps"] == 12 and result["end_reason"] == "timeout"
    assert result["house_file"] == TWO_ROOMS
    assert result["house_file_sha256"] == house_file_sha256(TWO_ROOMS) and result["house_size"] == "small"
    assert (result["noise_scale"], result["odometry_drift"]) == (1.0, False)  # the defaults, in every row
    text = html.read_text()
    assert len(text) > 1_000_000  # Meshcat's viewer is inlined
    assert external_resources(text) == []
    # Its caption: title, metrics, legend and the value maps' fixed colour scale.
    caption = text[text.index('<div id="clue-caption"'):][:5000]
    assert "vlfm \u2192 sofa (couch) \u00b7 house file two_rooms.json \u00b7 seed 2" in caption
    assert "timeout \u00b7 success 0 \u00b7 SPL 0.000 \u00b7 12 steps" in caption
    assert "verification viewpoints" in caption and "<span>0.0</span><span>0.5</span>" in caption
    # The egocentric panel: one small RGB | depth JPEG per tick, and the tick times
    # that follow Meshcat's clock.
    panel = text[text.index('<div id="clue-camera"'):]
    frames = json.loads(re.search(r"const frames=(\[.*?\]);", panel).group(1))
    times = json.loads(re.search(r"const times=(\[.*?\]);", panel).group(1))
    assert len(frames) == len(times) == 12 and times == sorted(times)
    jpeg = base64.b64decode(frames[-1].removeprefix("data:image/jpeg;base64,"))
    image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert image.shape == (144, 384, 3)
    assert sum(len(f) for f in frames) < 12 * 16_000  # small: ~6 kB of base64 a tick


def test_bad_inputs_are_one_line_errors(tmp_path, capsys):
    assert main(["episode", "run", "--scenario", SCENARIO, "--house", TWO_ROOMS,
                 "--target", "quantum flux capacitor"]) == 2
    assert "quantum flux capacitor" in capsys.readouterr().err
    broken = tmp_path / "house.json"
    broken.write_text('{"version": 1, "rooms": []}')
    assert main(["episode", "run", "--scenario", SCENARIO, "--house", str(broken)]) == 2
    err = capsys.readouterr().err
    assert "house.json" in err and err.count("\n") == 1


def test_method_replaces_the_preset_and_scenario_text_applies_over_it():
    from clue_drake.cli import build_parser
    from clue_drake.commands.episode import _overridden_scenario

    args = build_parser().parse_args(
        ["episode", "run", "--method", "vlfm", "--scenario-text", "{fusion: {mode: rooms_only}}"])
    scenario = _overridden_scenario(args)
    assert (scenario.method, scenario.fusion.mode) == ("vlfm", "rooms_only")
