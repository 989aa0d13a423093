"""Writing rendered frames to an animated GIF, atomically."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PIL import Image

from smallctl.atomic import atomic_path


def write_gif(path: Path, frames: Sequence[np.ndarray], fps: int = 8) -> None:
    """Write RGB ``frames`` (H×W×3 uint8) to ``path`` as a looping GIF via a temp file + rename."""
    if not frames:
        raise ValueError("no frames to write")
    images = [Image.fromarray(np.asarray(frame, dtype=np.uint8)) for frame in frames]
    with atomic_path(path) as temporary:
        images[0].save(temporary, format="GIF", save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
