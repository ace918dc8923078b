"""Drawing the walker and the terrain (Pillow); a matplotlib window for ``"human"`` mode."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np


def _pil() -> Any:
    try:
        from PIL import Image, ImageDraw
    except ImportError as e:  # pragma: no cover - depends on the environment
        import gymnasium as gym

        raise gym.error.DependencyNotInstalled(
            "rendering needs Pillow: pip install 'headstab-gym[render]'"
        ) from e
    return Image, ImageDraw


def draw_walker(data: Mapping[str, Any], width: int = 640, height: int = 480) -> np.ndarray:
    """An ``height x width x 3`` uint8 picture of the walker (``BatchEnv.render_data``)."""
    image_cls, draw_mod = _pil()
    img = image_cls.new("RGB", (width, height), (245, 245, 240))
    d = draw_mod.Draw(img)
    scale = height / 2.6  # pixels per metre: 2.6 m visible vertically
    hip = data["hip"]
    cx, cy = hip[0], hip[1] - 0.3

    def px(p: Any) -> tuple[float, float]:
        return (width / 2 + (p[0] - cx) * scale, height / 2 - (p[1] - cy) * scale)

    # terrain: piecewise-linear through the footholds, extended along the first/last slopes
    f = np.asarray(data["footholds"], dtype=np.float64).reshape(-1, 3)
    span = width / scale
    pts = []
    x0, y0, s0 = f[0]
    pts.append((x0 - span, y0 - span * np.tan(s0)))
    for x, y, _ in f:
        pts.append((x, y))
    xl, yl, sl = f[-1]
    pts.append((xl + span, yl + span * np.tan(sl)))
    poly = [px(p) for p in pts]
    d.polygon([*poly, (poly[-1][0], height), (poly[0][0], height)], fill=(200, 190, 170))
    d.line(poly, fill=(90, 70, 50), width=2)
    for x, y, _ in f:
        u, v = px((x, y))
        d.line([(u, v - 4), (u, v + 4)], fill=(90, 70, 50), width=1)

    lw = max(2, int(scale * 0.03))
    toe, sw = data["stance_toe"], data["swing_toe"]
    nb, hb = data["neck_base"], data["head_base"]
    d.line([px(toe), px(hip)], fill=(40, 90, 200), width=lw)
    d.line([px(hip), px(sw)], fill=(120, 150, 220), width=lw)
    d.line([px(hip), px(nb)], fill=(60, 60, 60), width=lw)
    d.line([px(nb), px(hb)], fill=(200, 120, 40), width=lw)
    masses = np.asarray(data["masses"]).reshape(-1, 2)
    d.line([px(hb), px(masses[4])], fill=(200, 60, 40), width=lw)
    radii = (0.05, 0.05, 0.07, 0.025, 0.06)
    for (mx, my), r in zip(masses, radii, strict=True):
        u, v = px((mx, my))
        rr = r * scale
        d.ellipse([u - rr, v - rr, u + rr, v + rr], fill=(30, 30, 30))
    d.text((8, 8), f"t = {data['time']:.2f} s   steps = {data['steps']}", fill=(0, 0, 0))
    return np.asarray(img, dtype=np.uint8)


class HumanViewer:
    """A matplotlib window showing frames at ``fps``."""

    def __init__(self, fps: int = 50) -> None:
        import matplotlib.pyplot as plt

        self._plt = plt
        plt.ion()
        self.fig, self.ax = plt.subplots()
        self.ax.set_axis_off()
        self._im: Any = None
        self._pause = 1.0 / max(1, fps)

    def show(self, frame: np.ndarray) -> None:
        if self._im is None:
            self._im = self.ax.imshow(frame)
        else:
            self._im.set_data(frame)
        self.fig.canvas.draw_idle()
        self._plt.pause(self._pause)

    def close(self) -> None:
        self._plt.close(self.fig)
