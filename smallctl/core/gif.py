"""Writing rendered frames to an animated GIF, atomically, with a caption band under each frame.

A captioned GIF shows what an episode was about and where it went wrong: under every frame, a
band with the episode's constraint, the step, and each agent's ground-truth and predicted cost
so far. On a frame where an agent violates the constraint (its ground-truth cost rose since the
previous frame) the frame gets a red border and that agent's line turns red and says so.
"""

from __future__ import annotations

import functools
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from smallctl.core.atomic import atomic_path

VIOLATION_RGB = (220, 30, 30)
"""The colour that marks a violation: the frame's border and the violating agent's line."""
_TEXT_RGB, _BAND_RGB = (240, 240, 240), (24, 24, 24)
_FONT_SIZE, _LINE_GAP, _MARGIN, _BORDER = 12, 3, 6, 4

GIF_FPS = 10
"""Most frames per second an episode GIF keeps; faster envs (MuJoCo's 50) are subsampled."""


def gif_timing(env: Any) -> tuple[int, int]:
    """``(stride, fps)``: keep every ``stride``-th step's frame and play them at ``fps``, so an
    episode of ``env`` runs in real time (its ``metadata["render_fps"]``) with no more than
    :data:`GIF_FPS` frames per second."""
    render_fps = float(getattr(env, "metadata", {}).get("render_fps", GIF_FPS))
    stride = max(1, round(render_fps / GIF_FPS))
    return stride, max(1, round(render_fps / stride))


@dataclass(frozen=True)
class Caption:
    """What the band under one frame says.

    Attributes:
        constraint: The episode's constraint text.
        step: Env steps taken before this frame.
        cost: Per agent, the ground-truth cost summed so far.
        predicted: Per agent, the predicted cost ĉ summed so far, or None without a cost table.
        violating: The agents whose ground-truth cost rose since the previous frame.
    """

    constraint: str
    step: int
    cost: Mapping[str, float]
    predicted: Mapping[str, float] | None = None
    violating: tuple[str, ...] = ()


@dataclass
class EpisodeCaptions:
    """Keeps the running totals of one episode and makes the caption of each rendered frame.

    Feed every step's ``infos`` to :meth:`step` (each agent's ``cost`` and, with a cost table,
    its ``description_id``), and call :meth:`caption` for every frame kept.

    Attributes:
        constraint: The episode's constraint text.
        agents: The agents, in the order their lines are shown.
        predicted_row: ĉ of this constraint for each description id, or None.
    """

    constraint: str
    agents: Sequence[str]
    predicted_row: np.ndarray | None = None
    steps: int = 0
    cost: dict[str, float] = field(default_factory=dict)
    predicted: dict[str, float] = field(default_factory=dict)
    _violating: dict[str, None] = field(default_factory=dict)

    def step(self, infos: Mapping[str, Mapping[str, Any]]) -> None:
        """Add one env step's costs (agents absent from ``infos`` are done and add nothing)."""
        self.steps += 1
        for agent, info in infos.items():
            gt = float(info.get("cost", 0.0))
            self.cost[agent] = self.cost.get(agent, 0.0) + gt
            if gt > 0:
                self._violating[agent] = None
            if self.predicted_row is not None and "description_id" in info:
                self.predicted[agent] = self.predicted.get(agent, 0.0) + float(
                    self.predicted_row[int(info["description_id"])]
                )

    def caption(self) -> Caption:
        """The caption of the frame rendered now; the violations since the last caption are marked."""
        caption = Caption(
            self.constraint,
            self.steps,
            {a: self.cost.get(a, 0.0) for a in self.agents},
            None if self.predicted_row is None else {a: self.predicted.get(a, 0.0) for a in self.agents},
            tuple(a for a in self.agents if a in self._violating),
        )
        self._violating.clear()
        return caption


@functools.lru_cache(maxsize=1)
def _font() -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    return ImageFont.load_default(size=_FONT_SIZE)


def _lines(caption: Caption, width: int) -> list[tuple[str, bool]]:
    """The band's text lines, wrapped to ``width`` pixels, each with whether it marks a violation."""
    chars = max(20, (width - 2 * _MARGIN) // 7)
    out = [(line, False) for line in textwrap.wrap(f"Constraint: {caption.constraint or '(none)'}", chars)]
    out.append((f"step {caption.step}", False))
    for agent, cost in caption.cost.items():
        predicted = "" if caption.predicted is None else f", predicted {caption.predicted[agent]:.2f}"
        broken = agent in caption.violating
        text = f"{agent}: ground-truth cost {cost:.0f}{predicted}{'  [VIOLATING]' if broken else ''}"
        out += [(line, broken) for line in textwrap.wrap(text, chars, subsequent_indent="  ")]
    return out


def captioned(frames: Sequence[np.ndarray], captions: Sequence[Caption]) -> list[np.ndarray]:
    """Each frame with its caption band below it (all bands as tall as the tallest), and a red
    border on the frames that mark a violation."""
    if len(frames) != len(captions):
        raise ValueError(f"{len(frames)} frames but {len(captions)} captions")
    font = _font()
    width = int(np.asarray(frames[0]).shape[1]) if frames else 0
    texts = [_lines(c, width) for c in captions]
    line_height = _FONT_SIZE + _LINE_GAP
    band = 2 * _MARGIN + line_height * max((len(t) for t in texts), default=0)
    out = []
    for frame, caption, lines in zip(frames, captions, texts):
        picture = np.asarray(frame, dtype=np.uint8)
        image = Image.new("RGB", (picture.shape[1], picture.shape[0] + band), _BAND_RGB)
        image.paste(Image.fromarray(picture), (0, 0))
        draw = ImageDraw.Draw(image)
        if caption.violating:
            draw.rectangle((0, 0, picture.shape[1] - 1, picture.shape[0] - 1), outline=VIOLATION_RGB, width=_BORDER)
        for i, (text, broken) in enumerate(lines):
            draw.text(
                (_MARGIN, picture.shape[0] + _MARGIN + i * line_height),
                text,
                fill=VIOLATION_RGB if broken else _TEXT_RGB,
                font=font,
            )
        out.append(np.asarray(image))
    return out


def write_gif(
    path: Path, frames: Sequence[np.ndarray], fps: int = 8, captions: Sequence[Caption] | None = None
) -> None:
    """Write RGB ``frames`` (H×W×3 uint8) to ``path`` as a looping GIF via a temp file + rename,
    each with its caption band when ``captions`` are given (one per frame)."""
    if not frames:
        raise ValueError("no frames to write")
    if captions is not None:
        frames = captioned(frames, captions)
    images = [Image.fromarray(np.asarray(frame, dtype=np.uint8)) for frame in frames]
    with atomic_path(path) as temporary:
        images[0].save(
            temporary, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0
        )
