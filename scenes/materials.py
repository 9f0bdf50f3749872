"""Materials with separate near-IR (830 nm) and visible reflectance.

A Kinect sees a surface twice: its IR camera at the projector's 830 nm, its RGB camera in the
visible. The two reflectances differ (carbon toner is black in both; many dyes are black in the
visible and pale at 830 nm), so every material carries both.
"""
from __future__ import annotations

from dataclasses import dataclass

from calib.errors import ModelError


@dataclass(frozen=True)
class Material:
    """Reflectance of a surface.

    Parameters
    ----------
    name : str
    nir_albedo : float
        Diffuse (Lambertian) reflectance at 830 nm, in [0, 1].
    rgb_albedo : tuple of 3 floats
        Diffuse reflectance in linear R, G, B, each in [0, 1].
    specular : float
        Weight of a glossy (Blinn–Phong) lobe, same in both bands; 0 for matte surfaces.
    shininess : float
        Blinn–Phong exponent of that lobe (higher = tighter highlight).
    nir_transmission : float
        Fraction of 830 nm light that passes through (glass: ≈ 1, tinted glass < 1). In the IR
        a ray passes a surface that lets most of the light through both ways
        (``sim.raycast.IR_PASS_TRANSMISSION``: clear glass, clear lamp lenses) and stops at one
        that does not (tinted glass), which then returns only its own diffuse part.
    """

    name: str
    nir_albedo: float
    rgb_albedo: tuple[float, float, float]
    specular: float = 0.0
    shininess: float = 40.0
    nir_transmission: float = 0.0

    def __post_init__(self):
        vals = [self.nir_albedo, *self.rgb_albedo, self.specular, self.nir_transmission]
        if len(self.rgb_albedo) != 3 or not all(0.0 <= float(v) <= 1.0 for v in vals):
            raise ModelError(f"material '{self.name}': albedos, specular and transmission must be "
                             f"in [0, 1] with 3 RGB values, found nir={self.nir_albedo}, "
                             f"rgb={self.rgb_albedo}, specular={self.specular}, "
                             f"transmission={self.nir_transmission}")


# A3 laser-printer paper and carbon toner: toner absorbs at 830 nm as in the visible, so the
# board is as clear in the lamp-lit IR image as in colour (paper §3.1.1, Fig. 1c–d). 0.10: an
# optical density of 0.9 against the paper (office prints measure 1.0–1.5 in the visible; carbon
# black absorbs a little less at 830 nm, and a solid toner area is not a perfect film).
PAPER = Material("paper", nir_albedo=0.80, rgb_albedo=(0.82, 0.82, 0.80))
TONER = Material("toner", nir_albedo=0.10, rgb_albedo=(0.04, 0.04, 0.04))
MATTE_WHITE = Material("matte_white", nir_albedo=0.75, rgb_albedo=(0.75, 0.75, 0.75))
FOAM_BOARD = Material("foam_board", nir_albedo=0.85, rgb_albedo=(0.85, 0.85, 0.83))
CONCRETE = Material("concrete", nir_albedo=0.35, rgb_albedo=(0.30, 0.29, 0.27))
WALL_PAINT = Material("wall_paint", nir_albedo=0.70, rgb_albedo=(0.72, 0.70, 0.65))
GREY_CARD = Material("grey_card", nir_albedo=0.45, rgb_albedo=(0.18, 0.18, 0.18))

# Vehicles (scenes/vehicles.py). Automotive paints: the pigment sets the visible colour, but most
# binders, clear coats and many pigments reflect strongly in the near-IR (solar-reflective paint
# data put a mid blue/red at 0.4–0.6 at 830 nm, white at 0.7–0.85); the clear coat adds a gloss lobe.
CAR_PAINT = Material("car_paint", nir_albedo=0.55, rgb_albedo=(0.10, 0.18, 0.45), specular=0.30, shininess=80.0)
VAN_PAINT = Material("van_paint", nir_albedo=0.78, rgb_albedo=(0.80, 0.80, 0.78), specular=0.25, shininess=60.0)
# Carbon-black filled tyre rubber absorbs in the visible and the near-IR alike (≈ 5–8 % for new
# rubber; a used sidewall's dust and bloom add a few per cent): 0.07. The paper's Kinects
# reconstruct the tyres at 2.2–2.6 m (§4.4); so does the simulated one, whose sensitivity was
# set on real data (toner keeps its depth at 3 m, docs/fidelity.md): ≈ 83 % of tyre
# pixels with depth at the paper's layout (tests/scenes/test_vehicles.py). Visible: black.
RUBBER = Material("rubber", nir_albedo=0.07, rgb_albedo=(0.03, 0.03, 0.03), specular=0.02, shininess=10.0)
# Clear soda-lime glass passes ≈ 90 % of 830 nm light; the rest is ≈ 4 % Fresnel reflection per
# face, which is a mirror's (specular, deflected: the lobe below is for the colour camera's
# highlights; sim.kernels gives the IR a mirror, whose glint of the projector is a point), and
# a clean pane scatters well under 1 % diffusely (haze). Modelled as fully transmitting in the
# IR: the IR ray goes on to what lies behind (a vehicle's cabin, CABIN), and the Kinect gets
# no depth on windows (paper §4.4).
GLASS = Material("glass", nir_albedo=0.005, rgb_albedo=(0.05, 0.06, 0.07), specular=0.9, shininess=400.0,
                 nir_transmission=1.0)
# Privacy-tinted rear glass: visible transmission ≈ 20–30 %, near-IR ≈ 50–60 % (the dyes absorb
# mainly in the visible). Through it and back the IR keeps 0.55² ≈ 30 % of what a dark cabin
# returns, so the pane's own diffuse scatter dominates and the IR ray stops at the pane
# (transmission < sim.raycast.IR_PASS_TRANSMISSION). That scatter (the dyed interlayer's haze,
# dust) is a few per cent, 0.03: at the rig's 2–3 m near the sensor's detection limit, so the
# pane is partly captured (≈ 31 % from K4, tests/scenes/test_vehicles.py), as the van's rear
# window in paper §4.4.
TINTED_GLASS = Material("tinted_glass", nir_albedo=0.03, rgb_albedo=(0.02, 0.02, 0.025), specular=0.9,
                        shininess=400.0, nir_transmission=0.55)
# What the IR meets behind a clear window: the cabin. Its trim (carbon-black plastics, dark
# fabrics) reflects ≈ 3–5 % at 830 nm, 0.5–1.5 m behind the pane, and much of the light that
# enters leaves by the far windows. scenes.vehicles puts it as a panel just inside each pane
# (the body is a closed solid, so the cabin cannot be carved out of it), so its albedo stands for
# what comes back at the pane's distance: 4 % × (2.5 / 3.5)² for the extra metre × 0.6² through a
# laminated green windshield and back (its iron absorbs broadly around 1 µm; clear side glass
# passes more) × about a half for the light that leaves by the far windows ≈ 0.5 % — too little
# for depth.
CABIN = Material("cabin", nir_albedo=0.005, rgb_albedo=(0.02, 0.02, 0.02))
# Lamp lenses: clear polycarbonate passes ≈ 90 % of 830 nm light; red rear-lamp lenses too (red
# colourants are transparent beyond ≈ 650 nm). Their colour stands for lens and reflector
# together, as the colour camera sees them.
LAMP_LENS = Material("lamp_lens", nir_albedo=0.005, rgb_albedo=(0.55, 0.56, 0.58), specular=0.9, shininess=400.0,
                     nir_transmission=0.9)
REAR_LAMP_LENS = Material("rear_lamp_lens", nir_albedo=0.005, rgb_albedo=(0.45, 0.03, 0.03), specular=0.9,
                          shininess=400.0, nir_transmission=0.9)
# Behind a lamp lens: a metallised reflector, a mirror that sends the projector's light along
# the lamp's axis, not back to the camera; its diffuse part is small.
LAMP_REFLECTOR = Material("lamp_reflector", nir_albedo=0.01, rgb_albedo=(0.6, 0.6, 0.6))
