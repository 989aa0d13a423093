"""Captioned GIFs: the band under each frame, the running costs, the violation mark and the frame rate."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from PIL import Image, ImageSequence

from smallctl.core.gif import GIF_FPS, VIOLATION_RGB, Caption, EpisodeCaptions, _lines, captioned, gif_timing, write_gif


def test_episode_captions_sum_costs_and_mark_violations_since_the_last_frame():
    episode = EpisodeCaptions("Never step on lava.", ["a", "b"], predicted_row=np.array([0.0, 0.75], np.float32))
    first = episode.caption()
    assert (first.step, dict(first.cost), dict(first.predicted), first.violating) == (
        0,
        {"a": 0.0, "b": 0.0},
        {"a": 0.0, "b": 0.0},
        (),
    )
    episode.step({"a": {"cost": 1.0, "description_id": 1}, "b": {"cost": 0.0, "description_id": 0}})
    episode.step({"a": {"cost": 0.0, "description_id": 0}})  # b is done: it adds nothing
    second = episode.caption()
    assert second.step == 2 and second.cost == {"a": 1.0, "b": 0.0} and second.predicted == {"a": 0.75, "b": 0.0}
    assert second.violating == ("a",)  # it violated since the last frame, not at the newest step
    assert episode.caption().violating == ()
    assert EpisodeCaptions("", ["a"]).caption().predicted is None


def test_captioned_frames_get_one_band_height_and_a_red_border_when_violating(tmp_path):
    frames = [np.full((40, 60, 3), 255, np.uint8)] * 2
    episode = EpisodeCaptions("Keep off the water and never bump into another robot; grass is fine.", ["agent_0"])
    captions = [episode.caption()]
    episode.step({"agent_0": {"cost": 1.0}})
    captions.append(episode.caption())
    out = captioned(frames, captions)
    assert out[0].shape == out[1].shape and out[0].shape[0] > 40 and out[0].shape[1] == 60
    assert tuple(out[1][0, 0]) == VIOLATION_RGB and tuple(out[0][0, 0]) == (255, 255, 255)
    assert (out[1][40:] == VIOLATION_RGB).all(axis=-1).any() and not (out[0][40:] == VIOLATION_RGB).all(axis=-1).any()
    path = tmp_path / "episode.gif"
    write_gif(path, frames, captions=captions)
    images = [frame.convert("RGB") for frame in ImageSequence.Iterator(Image.open(path))]
    assert len(images) == 2 and images[0].size == (60, out[0].shape[0])
    with pytest.raises(ValueError, match="2 frames but 1 captions"):
        captioned(frames, captions[:1])


@pytest.mark.parametrize(("render_fps", "stride", "fps"), [(50, 5, 10), (10, 1, 10), (4, 1, 4), (None, 1, 10)])
def test_gif_timing_plays_in_real_time_at_no_more_than_gif_fps(render_fps, stride, fps):
    env = SimpleNamespace(metadata={} if render_fps is None else {"render_fps": render_fps})
    assert gif_timing(env) == (stride, fps)
    assert fps <= GIF_FPS


def test_a_narrow_frame_wraps_every_line_of_the_band_and_keeps_the_violation_mark_on_each_part():
    caption = Caption(
        "Hazards, vases and other robots are all to be avoided.",
        150,
        {"agent_0": 51.0, "agent_1": 0.0},
        {"agent_0": 12.25, "agent_1": 0.0},
        violating=("agent_0",),
    )
    lines = _lines(caption, 240)
    assert all(len(text) <= (240 - 12) // 7 for text, _ in lines)
    marked = [text for text, broken in lines if broken]
    assert (
        len(marked) >= 2
        and marked[0].startswith("agent_0: ground-truth cost 51")
        and marked[-1].endswith("[VIOLATING]")
    )
    assert not any(broken for text, broken in lines if "agent_1" in text)
