"""Generate the sample environment map samples/env/sky.exr (deterministic, no randomness).

A 256 x 128 latitude-longitude map (fourtex.bump.envmap conventions: +y up, the centre column
looks along -z), linear float EXR (half), with structure at every scale so that blurry
and sharp reflections differ visibly:

* a sky gradient from a deep blue zenith to a pale horizon, and a dark warm ground;
* a sun (radiance 60, angular radius 3 degrees) at elevation 35 degrees, azimuth -40;
* two soft rectangular "area lights" (radiance 6 and 4) high in the sky behind and to
  the side, and a ring of 12 small bright lamps (radiance 12) just above the horizon,
  whose reflections break up visibly on a bumpy surface;
* a checkered band below the horizon (ground tiles), for high-frequency detail.

Run ``python samples/make_env.py [OUT_DIR]`` (default: samples/env next to this file).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from fourtex.bump.envmap import latlong_directions
from fourtex.io.images import write_image

WIDTH, HEIGHT = 256, 128


def _dir(elev_deg: float, azim_deg: float) -> np.ndarray:
    e, a = math.radians(elev_deg), math.radians(azim_deg)
    # azimuth 0 = -z (map centre), positive towards +x (phi = atan2(x, -z)).
    return np.array([math.cos(e) * math.sin(a), math.sin(e), -math.cos(e) * math.cos(a)])


def sky(width: int = WIDTH, height: int = HEIGHT) -> np.ndarray:
    """The environment, (H, W, 3) float64 linear radiance."""
    d = latlong_directions(width, height)
    y = d[..., 1]
    up = np.clip(y, 0.0, 1.0)[..., None]
    zenith = np.array([0.10, 0.22, 0.60])
    horizon = np.array([0.85, 0.90, 1.00])
    ground = np.array([0.12, 0.09, 0.06])
    img = np.where(y[..., None] >= 0, horizon + (zenith - horizon) * np.sqrt(up), ground)
    # Ground tiles: a checker in longitude x depression angle.
    phi = np.arctan2(d[..., 0], -d[..., 2])
    elev = np.arcsin(np.clip(y, -1, 1))
    checker = ((np.floor(phi / (2 * math.pi) * 24) + np.floor(-elev / math.radians(7.5))) % 2 == 0) & (y < 0)
    img = np.where(checker[..., None], img * 3.0, img)
    # Sun: a disc with a soft edge.
    sun = _dir(35.0, -40.0)
    ang = np.arccos(np.clip(d @ sun, -1, 1))
    disc = np.clip((math.radians(3.0) - ang) / math.radians(1.0) + 0.5, 0.0, 1.0)
    img = img + 60.0 * disc[..., None] * np.array([1.0, 0.92, 0.8])
    # Two soft rectangular area lights (in elevation x azimuth).
    az = np.degrees(phi)
    el = np.degrees(elev)
    for (e0, e1, a0, a1, rad, col) in ((50, 70, 120, 160, 6.0, (1.0, 1.0, 1.0)),
                                       (20, 30, -150, -100, 4.0, (0.9, 0.95, 1.0))):
        m = (el >= e0) & (el <= e1) & (az >= a0) & (az <= a1)
        img = img + rad * m[..., None] * np.array(col)
    # A ring of small lamps just above the horizon.
    for i in range(12):
        lamp = _dir(6.0, -180.0 + 30.0 * i + 15.0)
        a = np.arccos(np.clip(d @ lamp, -1, 1))
        img = img + 12.0 * (a < math.radians(2.0))[..., None] * np.array([1.0, 0.8, 0.5])
    return img


def main(out_dir=None) -> Path:
    out = Path(out_dir) if out_dir else Path(__file__).resolve().parent / "env"
    out.mkdir(parents=True, exist_ok=True)
    p = out / "sky.exr"
    write_image(p, sky(), dtype="half")
    return p


if __name__ == "__main__":
    print(main(sys.argv[1] if len(sys.argv) > 1 else None))
