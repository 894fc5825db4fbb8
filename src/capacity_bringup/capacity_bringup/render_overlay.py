"""The overlay of one run's frame (Pillow): sim time, strategy, lambda, reflexes and capacity bars.

Text at the top left: sim time (and the panel's title), the strategy and lambda (``/load_share``
shares[0]); from a reflex on, red text names it ('REFLEX left_arm panda_joint2'). At the bottom
left, per arm, a bar of its capacity (green) against its setpoint (white mark); the bar turns red
when the setpoint exceeds the capacity. The frame of a reflex gets a red border.
"""
from __future__ import annotations

import math
import os

import numpy as np

from .render_track import RunTrack

__all__ = ['Overlay']


class Overlay:
    """Draws the text and bars of one run onto a frame (Pillow, DejaVu Sans from matplotlib)."""

    def __init__(self, width: int, height: int):
        from PIL import ImageFont
        self.width, self.height = width, height
        self.size = max(10, int(round(height / 30)))
        self.font = self.bold = None
        self.lam = 'λ'
        try:
            import matplotlib
            fonts = os.path.join(matplotlib.get_data_path(), 'fonts', 'ttf')
            self.font = ImageFont.truetype(os.path.join(fonts, 'DejaVuSans.ttf'), self.size)
            self.bold = ImageFont.truetype(os.path.join(fonts, 'DejaVuSans-Bold.ttf'), self.size)
        except Exception:  # noqa: BLE001 - any font will do
            self.font = self.bold = ImageFont.load_default()
            self.lam = 'lambda'

    def draw(self, frame: np.ndarray, track: RunTrack, t: float, title: str = '',
             reflex_frame: bool = False) -> np.ndarray:
        from PIL import Image, ImageDraw
        img = Image.fromarray(frame)
        d = ImageDraw.Draw(img, 'RGBA')
        s, pad = self.size, max(4, self.size // 3)
        lines = [f't = {t:6.2f} s' + (f'   {title}' if title else '')]
        lam = track.share.hold(t) if track.share is not None else None
        strategy = track.strategy or '?'
        lines.append(f'{strategy}   {self.lam} = {lam[0]:.2f}' if lam is not None
                     else f'{strategy}   {self.lam} = –')
        y = pad
        for text in lines:
            d.rectangle((pad - 2, y - 1, pad + d.textlength(text, font=self.font) + 2, y + s + 2),
                        fill=(0, 0, 0, 140))
            d.text((pad, y), text, font=self.font, fill=(255, 255, 255))
            y += s + 4
        for ev in track.reflexes:
            if ev['time'] <= t + 1e-9:
                what = ev['joint'] if ev['reason'] == 'torque_limit' else \
                    ' '.join(x for x in (ev['joint'], ev['reason']) if x)
                text = f'REFLEX {ev["arm"]} {what}'.strip()
                d.rectangle((pad - 2, y - 1, pad + d.textlength(text, font=self.bold) + 2,
                             y + s + 2), fill=(0, 0, 0, 160))
                d.text((pad, y), text, font=self.bold, fill=(255, 40, 40))
                y += s + 4
        # capacity bars, bottom left: one row per arm
        bar_w = int(self.width * 0.42)
        x0 = pad + int(d.textlength('right_arm ', font=self.font)) + 4
        scale = track.force_scale
        for k, arm in enumerate(reversed(track.arms)):
            yb = self.height - pad - (k + 1) * (s + 8)
            cap = track.capacity[arm].hold(t) if arm in track.capacity else None
            sp = track.setpoint[arm].hold(t) if arm in track.setpoint else None
            cap = None if cap is None else float(cap[0])
            sp = None if sp is None else float(sp[0])
            d.rectangle((pad - 2, yb - 2, x0 + bar_w + 4 + d.textlength(' 000 / 000 N', font=self.font),
                         yb + s + 4), fill=(0, 0, 0, 140))
            d.text((pad, yb), arm, font=self.font, fill=(255, 255, 255))
            d.rectangle((x0, yb + 1, x0 + bar_w, yb + s + 1), outline=(200, 200, 200), width=1)
            over = cap is not None and sp is not None and sp > cap
            if cap is not None and math.isfinite(cap):
                w = int(np.clip(cap / scale, 0.0, 1.0) * (bar_w - 2))
                d.rectangle((x0 + 1, yb + 2, x0 + 1 + w, yb + s),
                            fill=(220, 50, 50) if over else (60, 190, 90))
            if sp is not None and math.isfinite(sp):
                xs = x0 + 1 + int(np.clip(sp / scale, 0.0, 1.0) * (bar_w - 2))
                d.rectangle((xs - 1, yb - 1, xs + 1, yb + s + 3), fill=(255, 255, 255))
            label = f' {_num(sp)} / {_num(cap)} N'
            d.text((x0 + bar_w + 4, yb), label, font=self.font,
                   fill=(255, 90, 90) if over else (255, 255, 255))
        legend = f'setpoint / capacity (bar: 0–{scale:.0f} N)'
        d.text((x0, self.height - pad - (len(track.arms) + 1) * (s + 8) + 4), legend,
               font=self.font, fill=(220, 220, 220))
        if reflex_frame:
            b = max(3, self.height // 80)
            d.rectangle((0, 0, self.width - 1, self.height - 1), outline=(255, 0, 0), width=b)
        return np.asarray(img)


def _num(x):
    return '–' if x is None or not math.isfinite(x) else f'{x:.0f}'
