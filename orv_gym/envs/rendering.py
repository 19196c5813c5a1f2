"""Frames of the muscle arm for ``render()``: PIL drawing, optional matplotlib window.

:class:`ArmRenderer` draws one RGB frame (``HEIGHT x WIDTH x 3`` uint8) of the
plant state with :mod:`PIL.ImageDraw` (no matplotlib in the drawing path):

* the pulley at the pivot, its spokes turning with the arm, the cable wrapped
  over it; the arm at ``theta = y[0]`` (0 horizontal, positive up) with the tip
  mass; a faint line at the reference angle of the task at time ``t``;
* the muscle bundle hanging below the pulley from a fixed floor anchor, one
  muscle per unit, joined by a yoke whose cable runs up to the pulley. Muscles
  are coloured by gauge pressure over the nominal supply pre-charge (blue 0 ->
  red 1). A taut muscle (fluid volume >= V(x_b) at the bundle contraction
  ``x_b = x_b0 + lever * theta``) is a solid spindle whose girth follows the
  McKibben radius at ``x_b``; a slack one is a thin pale wavy tube whose
  arc length is its free length ``l0 - x_free`` (longer than the bundle span,
  so it buckles);
* the valve: for the ORV one spool bar over ``spool_limits`` with the ports at
  ``2 k w`` (vent zone left of each port, supply zone right of it); for the MVS
  one small bar per spool over ``[-w, w]``; a marker at each spool position;
* a text line with t, the angle and the reference (deg) and the supply pressure.

Muscle lengths are drawn to one scale (rest length = 140 px) and the arm and
pulley to another: the picture is a schematic, not a scale drawing.

The renderer holds only parameters and plain numbers until :meth:`show` first
opens a matplotlib figure; caches (background image, packed parameters, the
figure) are dropped when pickled.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ..model import layout as L
from ..model.muscle import free_contraction, volume
from ..model.system import muscle_pressures
from ..params import STRAIN_MARGIN, SystemParams
from ..reference import half_cosine

WIDTH, HEIGHT = 600, 400

# --- colours -------------------------------------------------------------------
BACKGROUND = (250, 250, 246)
INK = (40, 40, 48)
MUTED = (130, 130, 140)
FAINT = (205, 205, 210)
ARM = (55, 60, 75)
TIP = (70, 75, 95)
PULLEY_FILL = (215, 218, 225)
CABLE = (90, 70, 50)
REFERENCE = (60, 170, 90)
GROUND = (120, 120, 125)
VENT_ZONE = (200, 218, 242)
SUPPLY_ZONE = (246, 205, 196)
MARKER = (20, 20, 20)
SLACK_OUTLINE = (105, 105, 118)
COLD = np.array([45.0, 95.0, 220.0])  # zero gauge pressure
HOT = np.array([225.0, 40.0, 35.0])  # at (and above) the nominal pre-charge
MID = np.array([165.0, 70.0, 170.0])

# --- geometry (pixels) -----------------------------------------------------------
PIVOT = (270.0, 105.0)
PULLEY_RADIUS = 30.0
ARM_LENGTH = 210.0
ARM_WIDTH = 8
GROUND_Y = 312.0  # the muscles' floor anchor
MUSCLE_REST_PX = 140.0  # a muscle's rest length on screen
BUNDLE_WIDTH_PX = 170.0
MAX_SPACING_PX = 34.0
CABLE_ATTACH_RAD = math.pi / 4  # where the cable is fixed on the pulley at theta = 0
VALVE_TOP = 338.0
BAR_X0, BAR_X1 = 96.0, 584.0
BAR_Y0, BAR_Y1 = 362.0, 378.0
SLACK_WAVES = 2  # periods of the wavy slack tube


def _colour_table(size: int = 256) -> list[tuple[int, int, int]]:
    """Blue -> purple -> red, ``size`` entries over pressure fraction 0 .. 1."""
    table = []
    for k in range(size):
        f = k / (size - 1)
        if f < 0.5:
            c = COLD + (MID - COLD) * (2.0 * f)
        else:
            c = MID + (HOT - MID) * (2.0 * f - 1.0)
        table.append(tuple(int(round(v)) for v in c))
    return table


_COLOURS = _colour_table()
_FONTS: dict[int, Any] = {}  # module-level: fonts do not pickle


def _font(size: int = 11):
    font = _FONTS.get(size)
    if font is None:
        try:
            font = ImageFont.load_default(size=size)
        except TypeError:  # Pillow < 10.1: the bitmap font, one size
            font = ImageFont.load_default()
        _FONTS[size] = font
    return font


def pressure_colour(fraction: float) -> tuple[int, int, int]:
    """Colour of a muscle at ``fraction`` of the nominal pre-charge (clipped to 0 .. 1)."""
    if not math.isfinite(fraction):
        fraction = 1.0
    k = int(round(min(max(fraction, 0.0), 1.0) * (len(_COLOURS) - 1)))
    return _COLOURS[k]


def _blend(colour, other, weight: float) -> tuple[int, int, int]:
    return tuple(int(round(c * (1.0 - weight) + o * weight)) for c, o in zip(colour, other))


def _radius_ratio(strain: float, cos0: float, sin0: float) -> float:
    """McKibben radius over rest radius at contraction strain ``strain`` (braid inextensible)."""
    s2 = 1.0 - ((1.0 - strain) * cos0) ** 2
    return math.sqrt(max(s2, 0.0)) / sin0


def _girth(ratio: float) -> float:
    """Drawn half-width over the base half-width: follows the radius, compressed so thin muscles stay visible."""
    return 0.5 + 0.5 * min(max(ratio, 0.0), 2.0)


class ArmRenderer:
    """Draws frames of one arm system; see the module docstring.

    ``nominal_params`` fixes the layout (valve type, number of units and spools)
    and the pressure colour scale (its supply pre-charge); ``draw`` takes the
    plant parameters of the episode, which may differ (randomized mass, bulk
    modulus ...) but must have the same layout.
    """

    width = WIDTH
    height = HEIGHT

    def __init__(self, nominal_params: SystemParams, human: bool = False) -> None:
        self.nominal = nominal_params
        self.human = bool(human)
        self.n_units = int(nominal_params.n_units)
        self.n_spools = int(nominal_params.n_spools)
        self.valve_type = nominal_params.valve_type
        self.slices = L.state_slices(self.n_units, self.n_spools)
        self.reference_pressure_pa = float(nominal_params.power.precharge_pressure_pa)
        self.spool_range = tuple(float(v) for v in L.spool_limits(nominal_params))
        self.port_width_m = float(nominal_params.valve.rated_stroke_m)
        n = self.n_units
        self.spacing = min(MAX_SPACING_PX, BUNDLE_WIDTH_PX / n)
        self.bundle_x = PIVOT[0] - PULLEY_RADIUS  # the cable leaves the pulley's left side
        self.muscle_x = [self.bundle_x + (i - 0.5 * (n - 1)) * self.spacing for i in range(n)]
        self.muscle_half_width = min(9.0, 0.3 * self.spacing)
        self._reset_caches()

    # ------------------------------------------------------------------ state
    def _reset_caches(self) -> None:
        self._background: Image.Image | None = None
        self._packed_for: SystemParams | None = None
        self._packed: np.ndarray | None = None
        self._pressures = np.zeros(self.n_units)
        self._fig = None
        self._image = None

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        for key in ("_background", "_packed_for", "_packed", "_fig", "_image"):
            state[key] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)

    def _packed_params(self, params: SystemParams) -> np.ndarray:
        if self._packed is None or not (params is self._packed_for or params == self._packed_for):
            if params.n_units != self.n_units or params.valve_type != self.valve_type:
                raise ValueError(
                    f"renderer built for {self.valve_type} with {self.n_units} units, got "
                    f"{params.valve_type} with {params.n_units} units"
                )
            self._packed = L.pack_params(params)
            self._packed_for = params
        return self._packed

    # ------------------------------------------------------------------ static part
    def _spool_bars(self) -> list[tuple[float, float, float, float]]:
        """(x0, x1, s_lo, s_hi) of each spool bar: pixel span and the spool range it shows."""
        lo, hi = self.spool_range
        if self.valve_type == "orv":
            return [(BAR_X0, BAR_X1, lo, hi)]
        gap = 10.0 if self.n_spools <= 6 else 4.0
        each = (BAR_X1 - BAR_X0 - gap * (self.n_spools - 1)) / self.n_spools
        return [(BAR_X0 + j * (each + gap), BAR_X0 + j * (each + gap) + each, lo, hi) for j in range(self.n_spools)]

    def _build_background(self) -> Image.Image:
        img = Image.new("RGB", (WIDTH, HEIGHT), BACKGROUND)
        d = ImageDraw.Draw(img)
        small = _font(10)
        font = _font(11)
        cx, cy = PIVOT
        # horizontal (0 deg) guide through the pivot
        for x in range(int(cx + PULLEY_RADIUS + 4), int(cx + ARM_LENGTH + 30), 8):
            d.line([(x, cy), (x + 3, cy)], fill=FAINT, width=1)
        d.text((cx + ARM_LENGTH + 32, cy - 6), "0", fill=MUTED, font=small)
        # floor anchor of the bundle, hatched
        xs = self.muscle_x
        gx0 = xs[0] - self.spacing * 0.5 - 6
        gx1 = xs[-1] + self.spacing * 0.5 + 6
        d.line([(gx0, GROUND_Y), (gx1, GROUND_Y)], fill=GROUND, width=3)
        for x in np.arange(gx0, gx1, 7.0):
            d.line([(x + 7, GROUND_Y + 1), (x, GROUND_Y + 8)], fill=GROUND, width=1)
        # pressure colour bar
        bx0, bx1, by = 12, 152, 46
        d.text((bx0, by - 16), "muscle pressure", fill=INK, font=font)
        for k in range(int(bx1 - bx0)):
            d.line([(bx0 + k, by), (bx0 + k, by + 9)], fill=pressure_colour(k / (bx1 - bx0 - 1)))
        d.rectangle([bx0, by, bx1, by + 9], outline=MUTED)
        d.text((bx0, by + 12), "0", fill=MUTED, font=small)
        label = f"{self.reference_pressure_pa / 1e3:.0f} kPa"
        d.text((bx1, by + 12), label, fill=MUTED, font=small, anchor="ra")
        # slack / taut legend
        ly = by + 34
        d.ellipse([bx0 + 2, ly, bx0 + 12, ly + 22], fill=pressure_colour(0.5), outline=INK, width=2)
        d.text((bx0 + 18, ly + 5), "taut", fill=INK, font=small)
        pts = [(bx0 + 76 + 4 * math.sin(2 * math.pi * 2 * u / 10), ly + 22 - 2.2 * u) for u in range(11)]
        d.line(pts, fill=SLACK_OUTLINE, width=1)
        d.line([(x + 5, y) for x, y in pts], fill=SLACK_OUTLINE, width=1)
        d.text((bx0 + 90, ly + 5), "slack", fill=INK, font=small)
        d.line([(bx0, ly + 34), (bx0 + 22, ly + 34)], fill=REFERENCE, width=2)
        d.text((bx0 + 28, ly + 28), "reference", fill=INK, font=small)
        # valve panel
        d.line([(8, VALVE_TOP - 4), (WIDTH - 8, VALVE_TOP - 4)], fill=FAINT, width=1)
        title = "ORV spool" if self.valve_type == "orv" else "MVS spools"
        d.text((8, BAR_Y0 - 14), title, fill=INK, font=font)
        d.rectangle([WIDTH - 150, VALVE_TOP + 2, WIDTH - 140, VALVE_TOP + 10], fill=VENT_ZONE, outline=MUTED)
        d.text((WIDTH - 136, VALVE_TOP + 1), "vent", fill=MUTED, font=small)
        d.rectangle([WIDTH - 100, VALVE_TOP + 2, WIDTH - 90, VALVE_TOP + 10], fill=SUPPLY_ZONE, outline=MUTED)
        d.text((WIDTH - 86, VALVE_TOP + 1), "supply", fill=MUTED, font=small)
        w = self.port_width_m
        for j, (x0, x1, lo, hi) in enumerate(self._spool_bars()):
            scale = (x1 - x0) / (hi - lo)
            ports = range(self.n_units) if self.valve_type == "orv" else [0]
            for k in ports:
                a = 2.0 * k * w if self.valve_type == "orv" else 0.0
                xa = x0 + (a - lo) * scale
                d.rectangle([max(x0, xa - w * scale), BAR_Y0, xa, BAR_Y1], fill=VENT_ZONE)
                d.rectangle([xa, BAR_Y0, min(x1, xa + w * scale), BAR_Y1], fill=SUPPLY_ZONE)
                d.line([(xa, BAR_Y0 - 2), (xa, BAR_Y1 + 2)], fill=MUTED, width=1)
                name = str(k + 1) if self.valve_type == "orv" else str(j + 1)
                d.text((xa, BAR_Y0 - 3), name, fill=MUTED, font=small, anchor="mb")
            d.rectangle([x0, BAR_Y0, x1, BAR_Y1], outline=MUTED, width=1)
        return img

    # ------------------------------------------------------------------ frame
    def draw(self, y: np.ndarray, params: SystemParams | None, task: Any, t: float) -> np.ndarray:
        """One RGB frame, ``(HEIGHT, WIDTH, 3)`` uint8, of state ``y`` at time ``t``.

        ``task`` = [initial angle rad, rise rad, period s, duration s] (or None:
        no reference line).
        """
        params = self.nominal if params is None else params
        y = np.ascontiguousarray(y, dtype=np.float64)
        p = self._packed_params(params)
        pressures = self._pressures
        supply = muscle_pressures(y, p, pressures)
        if self._background is None:
            self._background = self._build_background()
        img = self._background.copy()
        d = ImageDraw.Draw(img)

        theta = float(y[0])
        ref = None
        if task is not None and len(task) >= 3 and float(task[2]) > 0.0:
            ref = float(half_cosine(float(t), float(task[0]), float(task[1]), float(task[2]))[0])

        self._draw_muscles(d, y, params, theta, pressures)
        self._draw_arm(d, theta, ref, params)
        self._draw_spools(d, y[self.slices["spool"]])
        ref_text = "   --" if ref is None else f"{math.degrees(ref):+6.1f}"
        text = (
            f"t = {float(t):6.3f} s    angle = {math.degrees(theta):+6.1f} deg    "
            f"ref = {ref_text} deg    supply = {supply / 1e3:4.0f} kPa"
        )
        d.text((8, 5), text, fill=INK, font=_font(12))
        return np.asarray(img, dtype=np.uint8).copy()

    def _draw_arm(self, d: ImageDraw.ImageDraw, theta: float, ref: float | None, params: SystemParams) -> None:
        cx, cy = PIVOT
        R = PULLEY_RADIUS
        if ref is not None:
            c, s = math.cos(ref), math.sin(ref)
            d.line([(cx + R * c, cy - R * s), (cx + (ARM_LENGTH + 24) * c, cy - (ARM_LENGTH + 24) * s)],
                   fill=_blend(REFERENCE, BACKGROUND, 0.35), width=3)
        # pulley, spokes turning with the arm, cable wrapped from the left tangent to its fixing
        d.ellipse([cx - R, cy - R, cx + R, cy + R], fill=PULLEY_FILL, outline=INK, width=2)
        for k in range(3):
            a = theta + math.pi / 2 + k * 2 * math.pi / 3
            d.line([(cx, cy), (cx + (R - 5) * math.cos(a), cy - (R - 5) * math.sin(a))], fill=MUTED, width=2)
        attach = CABLE_ATTACH_RAD + theta
        if attach < math.pi:
            d.arc([cx - R, cy - R, cx + R, cy + R], start=180.0, end=360.0 - math.degrees(attach), fill=CABLE, width=3)
            d.ellipse([cx + R * math.cos(attach) - 3, cy - R * math.sin(attach) - 3,
                       cx + R * math.cos(attach) + 3, cy - R * math.sin(attach) + 3], fill=CABLE)
        # arm and tip mass
        c, s = math.cos(theta), math.sin(theta)
        tip = (cx + ARM_LENGTH * c, cy - ARM_LENGTH * s)
        d.line([(cx, cy), tip], fill=ARM, width=ARM_WIDTH)
        r_tip = 6.0 + 5.0 * max(params.arm.tip_mass_kg, 0.0) ** (1.0 / 3.0)
        d.ellipse([tip[0] - r_tip, tip[1] - r_tip, tip[0] + r_tip, tip[1] + r_tip], fill=TIP, outline=INK, width=1)
        d.ellipse([cx - 5, cy - 5, cx + 5, cy + 5], fill=INK)

    def _draw_muscles(self, d, y, params: SystemParams, theta: float, pressures: np.ndarray) -> None:
        mu, arm = params.muscle, params.arm
        l0, r0, a, b = mu.rest_length_m, mu.rest_radius_m, mu.a, mu.b
        cos0, sin0 = math.cos(mu.rest_braid_angle_rad), math.sin(mu.rest_braid_angle_rad)
        xb = arm.bundle_offset_m + arm.lever_m * theta
        # the model evaluates the muscles inside the window's margins; so does the picture
        xb = min(max(xb, (mu.min_contraction_strain + STRAIN_MARGIN) * l0),
                 (mu.max_contraction_strain - STRAIN_MARGIN) * l0)
        Vb = volume(xb, l0, r0, a, b)
        strain_b = xb / l0
        span = MUSCLE_REST_PX * (1.0 - strain_b)  # anchor -> yoke on screen
        top = GROUND_Y - span
        hw0 = self.muscle_half_width
        sp = self.spacing
        fluid = y[self.slices["fluid_volume"]]
        xs = self.muscle_x
        # cable from the yoke up to the pulley's left tangent, then the yoke
        d.line([(self.bundle_x, top), (self.bundle_x, PIVOT[1])], fill=CABLE, width=3)
        d.line([(xs[0] - 0.5 * sp + 2, top), (xs[-1] + 0.5 * sp - 2, top)], fill=INK, width=5)
        labels = self.n_units <= 6
        small = _font(10) if labels else None
        for i, x in enumerate(xs):
            m = float(fluid[i])
            colour = pressure_colour(pressures[i] / self.reference_pressure_pa)
            taut = m >= Vb * (1.0 - 1e-9)
            if taut:
                hw = hw0 * _girth(_radius_ratio(strain_b, cos0, sin0))
                d.rectangle([x - 2, top, x + 2, GROUND_Y], fill=INK)  # end fittings' rod
                d.ellipse([x - hw, top + 3, x + hw, GROUND_Y - 3], fill=colour, outline=INK, width=2)
            else:
                x_free = free_contraction(max(m, 0.0), l0, r0, a, b)
                free_px = MUSCLE_REST_PX * (1.0 - x_free / l0)
                excess = max(free_px - span, 0.0)
                # a sine of k periods over the span has about this arc length excess
                amp = span / (math.pi * SLACK_WAVES) * math.sqrt(excess / span)
                hw = hw0 * _girth(_radius_ratio(x_free / l0, cos0, sin0)) * 0.6
                amp = min(amp, max(0.5 * sp - hw - 1.0, 0.0))
                self._draw_slack(d, x, top + 3, GROUND_Y - 3, amp, hw, _blend(colour, BACKGROUND, 0.5))
            if labels:
                d.text((x, GROUND_Y + 10), f"{pressures[i] / 1e3:.0f}", fill=MUTED, font=small, anchor="ma")
        if labels:
            d.text((xs[-1] + 0.5 * sp + 8, GROUND_Y + 10), "kPa", fill=MUTED, font=small)

    @staticmethod
    def _draw_slack(d, x: float, top: float, bottom: float, amp: float, hw: float, fill) -> None:
        steps = 24
        left, right = [], []
        for k in range(steps + 1):
            u = k / steps
            yy = bottom - (bottom - top) * u
            xc = x + amp * math.sin(2.0 * math.pi * SLACK_WAVES * u)
            taper = 0.45 + 0.55 * math.sin(math.pi * u)  # pinched at the fittings
            left.append((xc - hw * taper, yy))
            right.append((xc + hw * taper, yy))
        d.polygon(left + right[::-1], fill=fill)
        d.line(left, fill=SLACK_OUTLINE, width=1)
        d.line(right, fill=SLACK_OUTLINE, width=1)

    def _draw_spools(self, d, spools: np.ndarray) -> None:
        font = _font(10)
        for j, (x0, x1, lo, hi) in enumerate(self._spool_bars()):
            s = float(spools[j])
            f = (min(max(s, lo), hi) - lo) / (hi - lo)
            xs = x0 + f * (x1 - x0)
            d.line([(xs, BAR_Y0 - 4), (xs, BAR_Y1 + 4)], fill=MARKER, width=2)
            d.polygon([(xs, BAR_Y1 + 2), (xs - 5, BAR_Y1 + 10), (xs + 5, BAR_Y1 + 10)], fill=MARKER)
            if self.valve_type == "orv":
                d.text((8, BAR_Y1 - 4), f"s = {s * 1e3:+.2f} mm", fill=MUTED, font=font)

    # ------------------------------------------------------------------ window
    def show(self, frame: np.ndarray, frame_period_s: float) -> None:
        """Show ``frame`` in a matplotlib figure (made on the first call).

        With an interactive backend the figure's event loop runs for
        ``frame_period_s`` (what ``plt.pause`` does, but for this figure only and
        without raising the window every frame); with a non-interactive one
        (Agg, headless) the figure is just redrawn into its canvas.
        """
        import matplotlib.pyplot as plt

        fig = self._fig
        if fig is None or not plt.fignum_exists(fig.number):
            h, w = frame.shape[:2]
            fig = plt.figure(figsize=(w / 100.0, h / 100.0), dpi=100)
            try:
                fig.canvas.manager.set_window_title("orv_gym arm")
            except Exception:  # headless canvases have no window
                pass
            ax = fig.add_axes((0.0, 0.0, 1.0, 1.0))
            ax.set_axis_off()
            self._image = ax.imshow(frame, interpolation="nearest")
            self._fig = fig
            if self._interactive():
                fig.show()
        else:
            self._image.set_data(frame)
        if self._interactive():
            fig.canvas.draw_idle()
            fig.canvas.flush_events()
            fig.canvas.start_event_loop(max(float(frame_period_s), 1e-3))
        else:
            fig.canvas.draw()

    def _interactive(self) -> bool:
        canvas = None if self._fig is None else self._fig.canvas
        return canvas is not None and getattr(type(canvas), "required_interactive_framework", None) is not None

    def close(self) -> None:
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
        self._fig = None
        self._image = None
