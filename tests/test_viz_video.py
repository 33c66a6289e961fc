"""`episode run --video`: an MP4 or GIF with one frame per tick and a last frame with the
metrics, the size it says, written only when the episode completes."""

import json

import imageio.v2 as imageio
import numpy as np
import pytest

from clue_drake.cli import main
from clue_drake.viz.video import FRAME_SIZE


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_video_has_one_frame_per_tick_and_a_metrics_frame(tmp_path, capsys, suffix):
    video = tmp_path / f"episode{suffix}"
    assert main(["episode", "run", "--house-seed", "3", "--target", "bed", "--max-steps", "6",
                 "--json", "--video", str(video)]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["steps"] == 6
    frames = [frame for frame in imageio.get_reader(video)]  # (its len() is inf for MP4)
    assert len(frames) == result["steps"] + 1
    assert frames[0].shape[:2] == (FRAME_SIZE[1], FRAME_SIZE[0])
    # Frames are drawn, not blank: the image panels differ between the first and the last.
    assert np.abs(frames[0][..., :3].astype(int) - frames[-1][..., :3].astype(int)).mean() > 1
    assert sorted(p.name for p in tmp_path.iterdir()) == [video.name]  # no temporary left


def test_a_video_name_without_mp4_or_gif_is_refused_before_the_run(tmp_path, capsys):
    assert main(["episode", "run", "--max-steps", "1", "--video", str(tmp_path / "e.avi")]) == 2
    assert "e.avi: a video is written as .mp4 or .gif" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
