"""The README's pictures: a still from a real run's video and one of its figures.

    python scripts/readme_media.py        # runs `teleop-mj run --quality full` (lift, endob) into a temporary folder

Writes docs/rig_t3s.png (frame at t = 3 s of video.mp4, the body lifted) and docs/fig5_position_tracking.png.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

import imageio.v3 as iio

from teleop_mj.cli import main as teleop_mj

DOCS = Path(__file__).resolve().parent.parent / "docs"


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        code = teleop_mj(["run", "--out", str(out), "--quiet", "--no-rerun", "--quality", "full"])
        if code != 0:
            return code
        DOCS.mkdir(exist_ok=True)
        frame = iio.imread(out / "video.mp4", index=3 * 30)  # 30 fps: t = 3 s
        iio.imwrite(DOCS / "rig_t3s.png", frame)
        shutil.copy(out / "figures" / "fig5_position_tracking.png", DOCS / "fig5_position_tracking.png")
    print(f"wrote {DOCS / 'rig_t3s.png'} and {DOCS / 'fig5_position_tracking.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
