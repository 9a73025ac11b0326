"""The procedural shape families: one builder per category that draws its parameters, builds the solid and labels its faces.

Each builder takes ``(family, draw)`` and returns a :class:`~sixdtg.assets.procedural_geometry.Shape`;
:func:`sixdtg.assets.procedural.make_object` picks the family, runs the builder and exports the mesh.
The family names, the parts each builder assigns and the band heights live here with the builders.

Part rules (face -> part), per category
---------------------------------------
Faces are tracked back to the manifold3d primitive they came from (``as_original`` ids and the
``run_original_id`` runs of the output mesh) and then split by height bands; band boundaries are
cut into the mesh (edges crossing a band plane are split) so that no face straddles two bands.
The band test uses the face centroid, nudged by 1e-6 m against the face normal, so a horizontal
face lying on a boundary belongs to the band it faces away from.

* mug: ``handle`` = faces of the handle primitive; ``rim`` = every other face within 1.2 cm of the
  top edge (outer side, top annulus and inner side); ``inner`` = cavity surface below the rim band
  (inner wall and cavity floor); ``bottom`` = outer underside and the 2 mm bottom chamfer;
  ``body`` = outer side wall below the rim band.
* bottle: height bands of the face centroid: ``bottom`` below 1.2 cm (underside and the lowest
  band of the side), ``lower_body`` up to half the body height, ``upper_body`` up to the top of the
  body, ``shoulder`` up to the base of the neck, ``neck`` up to the cap, ``cap`` above.
* knife: ``handle`` = handle, bolster-free grip and rounded butt; ``blade`` = blade with its short
  exposed tang.
* hat: ``crown`` = the crown shell; ``brim`` = visor (baseball cap), round brim (brimmed hat) or
  folded cuff (beanie); ``button`` = the button / pom on top (no faces for the brimmed hat, which
  has none).
* bowl: ``rim`` = every face within 1.5 cm of the top edge (both sides and the top annulus);
  ``foot`` = the foot ring plus the outer surface below the foot height (flat base and lowest
  8 mm for bowls without a ring; recessed underside for the footed bowl); ``inner`` = cavity
  surface below the rim band; ``wall`` = remaining outer surface.
* scissors: ``loop`` = finger loops and the shanks joining them to the pivot; ``pivot`` = screw
  head and nut; ``blade`` = the two blades.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from sixdtg import detmath
from sixdtg.assets.procedural_geometry import (
    LATHE_SEGS,
    SMALL_SEGS,
    Draw,
    Shape,
    lathe,
    m3d,
    polygon,
    superellipse,
    tag,
    torus,
    zeff,
)

FAMILIES: dict[str, tuple[str, ...]] = {
    "mug": ("cylinder_mug", "conical_mug", "barrel_mug"),
    "bottle": ("round_bottle", "square_bottle", "wine_bottle", "flask_bottle"),
    "knife": ("chef_knife", "bread_knife", "cleaver", "paring_knife"),
    "hat": ("baseball_cap", "brimmed_hat", "beanie"),
    "bowl": ("hemispherical_bowl", "conical_bowl", "footed_bowl"),
    "scissors": ("office_scissors", "long_scissors", "kitchen_scissors"),
}
"""Shape families per category (the order fixes ``index % n`` -> family)."""

PARTS_USED: dict[str, frozenset[str]] = {
    "mug": frozenset({"handle", "body", "rim", "inner", "bottom"}),
    "bottle": frozenset({"cap", "neck", "shoulder", "upper_body", "lower_body", "bottom"}),
    "knife": frozenset({"handle", "blade"}),
    "hat": frozenset({"brim", "crown", "button"}),
    "bowl": frozenset({"rim", "wall", "inner", "foot"}),
    "scissors": frozenset({"loop", "pivot", "blade"}),
}
"""Part names the geometry code below assigns; checked against ``procedural_parts()``."""

OPTIONAL_PARTS: dict[str, frozenset[str]] = {"hat": frozenset({"button"})}
"""Parts that some families of a category legitimately leave without faces (every other part of
``procedural_parts()`` has faces on every object)."""

MUG_RIM_BAND = 0.012
"""Height (m) of the mug rim band below the top edge."""
BOWL_RIM_BAND = 0.015
"""Height (m) of the bowl rim band below the top edge."""
BOTTLE_BOTTOM_BAND = 0.012
"""Height (m) of the bottle bottom band."""


# ----------------------------------------------------------------------------------------------
# mug


def _mug_handle(d: Draw, H: float, ro: Callable):
    """The mug's handle (untagged): a torus segment or a rounded loop, against the outer radius ``ro(z)``."""
    m3 = m3d()
    style = d.choice("handle_style", ("torus", "loop"))
    if style == "torus":
        r = d.u("handle_thickness", 0.008, 0.014) / 2.0
        Rm = d.u("handle_radius", 0.021, 0.027)
        zc = H * d.u("handle_height_frac", 0.47, 0.53)
        zc = min(zc, H - 0.005 - Rm - r)
        off = Rm * d.u("handle_offset_frac", 0.25, 0.4)
        xc = float(ro(zc)) + off
        handle = torus(Rm, r, 48, 16).rotate((90.0, 0.0, 0.0)).translate((xc, 0.0, zc))
    else:
        bt = d.u("handle_thickness", 0.008, 0.014)
        hw = d.u("handle_width", 0.008, 0.014)
        z0 = H * d.u("handle_bottom_frac", 0.12, 0.2)
        z1 = H * d.u("handle_top_frac", 0.82, 0.9)
        hole_w = d.u("handle_hole_width", 0.02, 0.028)
        zz = np.linspace(z0, z1, 16)
        x0 = float(ro(zz).min()) - bt - 0.002
        x1 = float(ro(zz).max()) + hole_w + bt
        rc_out = 0.6 * bt
        rc_in = 0.004
        outer_cs = (
            m3.CrossSection.square((x1 - x0 - 2 * rc_out, z1 - z0 - 2 * rc_out))
            .translate((x0 + rc_out, z0 + rc_out))
            .offset(rc_out, m3.JoinType.Round, 2.0, 32)
        )
        wi, hi = x1 - x0 - 2 * bt, z1 - z0 - 2 * bt
        inner_cs = (
            m3.CrossSection.square((wi - 2 * rc_in, hi - 2 * rc_in))
            .translate((x0 + bt + rc_in, z0 + bt + rc_in))
            .offset(rc_in, m3.JoinType.Round, 2.0, 32)
        )
        loop = outer_cs - inner_cs
        handle = m3.Manifold.extrude(loop, hw).rotate((90.0, 0.0, 0.0)).translate((0.0, hw / 2.0, 0.0))
    return handle


def _build_mug(family: str, d: Draw) -> Shape:
    H = d.u("height", 0.08, 0.11)
    t = d.u("wall", 0.0032, 0.006)
    base = d.u("base", 0.005, 0.009)
    if family == "cylinder_mug":
        D = d.u("diameter", 0.060, 0.074)

        def ro(z):
            return np.full_like(np.asarray(z, dtype=np.float64), D / 2.0)

    elif family == "conical_mug":
        Dt = d.u("top_diameter", 0.064, 0.074)
        Db = d.u("bottom_diameter", Dt - 0.016, Dt - 0.006)

        def ro(z):
            return Db / 2.0 + (Dt - Db) / 2.0 * np.asarray(z, dtype=np.float64) / H

    else:  # barrel
        De = d.u("end_diameter", 0.056, 0.064)
        bulge = d.u("bulge", 0.002, min(0.005, (0.074 - De) / 2.0))

        def ro(z):
            return De / 2.0 + bulge * detmath.sin(np.pi * np.asarray(z, dtype=np.float64) / H)

    ch = 0.002
    zs = np.linspace(ch, H, 14)
    outer = [(0.0, 0.0), (float(ro(0.0)) - ch, 0.0)] + [(float(ro(z)), z) for z in zs] + [(0.0, H)]
    zi = np.linspace(base, H, 14)
    cavity = [(0.0, base)] + [(float(ro(z)) - t, z) for z in zi] + [(float(ro(H)) - t, H + 0.01), (0.0, H + 0.01)]
    OUTER, CAVITY, HANDLE = 0, 1, 2
    groups: dict = {}
    solid = tag(lathe(outer), OUTER, groups)
    hole = tag(lathe(cavity), CAVITY, groups)

    handle = _mug_handle(d, H, ro)
    handle = tag(handle, HANDLE, groups)
    man = (solid + handle) - hole
    top = H - MUG_RIM_BAND
    names = ("handle", "body", "rim", "inner", "bottom")

    def label(g, c, n):
        z = zeff(c, n)
        lab = np.full(len(g), 1)
        lab[(g == OUTER) & (c[:, 2] < ch + 1e-6) & (n[:, 2] < -0.3)] = 4
        lab[g == CAVITY] = 3
        lab[z > top] = 2
        lab[g == HANDLE] = 0
        return lab

    return Shape(man, groups, names, [top], label)


# ----------------------------------------------------------------------------------------------
# bottle


def _cap_profile(rc: float, z_cap: float, H: float, cr: float) -> list:
    th = np.linspace(0.0, np.pi / 2.0, 5)
    arc = [(rc - cr + cr * math.cos(a), H - cr + cr * math.sin(a)) for a in th]
    return [(rc, z_cap)] + arc + [(0.0, H)]


# Parameter ranges (m) per bottle family, drawn in this order.
_BOTTLE_RANGES = {
    "round_bottle": (
        ("height", 0.15, 0.26),
        ("body_diameter", 0.045, 0.072),
        ("neck_diameter", 0.02, 0.032),
        ("shoulder_height", 0.025, 0.045),
        ("neck_height", 0.015, 0.03),
        ("cap_height", 0.012, 0.022),
    ),
    "wine_bottle": (
        ("height", 0.28, 0.30),
        ("body_diameter", 0.068, 0.072),
        ("neck_diameter", 0.025, 0.03),
        ("shoulder_height", 0.05, 0.07),
        ("neck_height", 0.06, 0.08),
        ("cap_height", 0.03, 0.045),
    ),
    "flask_bottle": (
        ("height", 0.16, 0.24),
        ("body_diameter", 0.06, 0.072),
        ("neck_diameter", 0.02, 0.035),
        ("shoulder_height", 0.015, 0.03),
        ("neck_height", 0.025, 0.04),
        ("cap_height", 0.012, 0.022),
    ),
    "square_bottle": (
        ("height", 0.16, 0.26),
        ("body_width", 0.045, 0.065),
        ("neck_diameter", 0.02, 0.032),
        ("shoulder_height", 0.025, 0.045),
        ("neck_height", 0.015, 0.03),
        ("cap_height", 0.012, 0.022),
    ),
}


def _build_bottle(family: str, d: Draw) -> Shape:
    m3 = m3d()
    BODY = 0
    groups: dict = {}
    v = {name: d.u(name, lo, hi) for name, lo, hi in _BOTTLE_RANGES[family]}
    H, hs, hn, hc = v["height"], v["shoulder_height"], v["neck_height"], v["cap_height"]
    R = v.get("body_diameter", v.get("body_width")) / 2.0
    rn = v["neck_diameter"] / 2.0
    rc = rn + d.u("cap_overhang", 0.0015, 0.003)
    cr = 0.0015
    hb = H - hc - hn - hs
    z_sh, z_neck, z_cap = hb, hb + hs, H - hc
    cap = _cap_profile(rc, z_cap, H, cr)

    if family == "square_bottle":
        rr = d.u("corner_radius", 0.006, 0.8 * R)
        side = 2 * R - 2 * rr
        cs = m3.CrossSection.square((side, side), True).offset(rr, m3.JoinType.Round, 2.0, 40)
        prism = m3.Manifold.extrude(cs, hb)
        collar = m3.Manifold.cylinder(0.001, rn + 0.001, rn + 0.001, LATHE_SEGS)
        collar = collar.translate((0.0, 0.0, z_neck - 0.001))
        lower = m3.Manifold.batch_hull([prism, collar])
        neck = lathe([(0.0, z_neck - 0.003), (rn, z_neck - 0.003), (rn, z_cap)] + cap)
        man = tag(lower + neck, BODY, groups)
    else:
        bev = 0.003
        prof = [(0.0, 0.0), (R - bev, 0.0), (R, bev)]
        if family == "flask_bottle":
            heel = d.u("heel_height", 0.012, 0.022)
            rs = R * d.u("cone_top_frac", 0.55, 0.7)
            prof += [(R, heel)]
            for u in np.linspace(0.0, 1.0, 8)[1:]:
                prof.append((R + (rs - R) * u, heel + (z_sh - heel) * u))
            th = np.linspace(0.0, np.pi / 2.0, 10)[1:]
            prof += [(rn + (rs - rn) * math.cos(a), z_sh + hs * math.sin(a)) for a in th]
        elif family == "wine_bottle":
            prof += [(R, z_sh)]
            for u in np.linspace(0.0, 1.0, 14)[1:]:
                prof.append((rn + (R - rn) * (1.0 + math.cos(math.pi * u)) / 2.0, z_sh + hs * u))
        else:
            prof += [(R, z_sh)]
            th = np.linspace(0.0, np.pi / 2.0, 12)[1:]
            prof += [(rn + (R - rn) * math.cos(a), z_sh + hs * math.sin(a)) for a in th]
        prof += [(rn, z_cap)] + cap
        man = tag(lathe(prof), BODY, groups)

    levels = [BOTTLE_BOTTOM_BAND, hb / 2.0, z_sh, z_neck, z_cap]
    names = ("bottom", "lower_body", "upper_body", "shoulder", "neck", "cap")
    edges = np.array(levels)

    def label(g, c, n):
        return np.searchsorted(edges, zeff(c, n), side="right")

    return Shape(man, groups, names, levels, label)


# ----------------------------------------------------------------------------------------------
# knife


def _blade_edges(family: str, d: Draw, x0: float, Lb: float, hb: float, ys: float, ye: float):
    """``(xs, spine(xs), edge(xs))``: the knife blade's spine and edge over x in [x0, Lb], meeting at the tip."""
    xs = np.linspace(x0, Lb, 40)
    u = (xs - x0) / (Lb - x0)
    if family == "chef_knife":
        ytip = ys - hb * d.u("tip_drop_frac", 0.1, 0.25)
        k = d.u("belly_exponent", 2.5, 4.0)
        us = np.clip((u - 0.55) / 0.45, 0.0, 1.0)
        spine = ys - (ys - ytip) * us**2
        edge = ye + (ytip - ye) * detmath.power(u, k)
    elif family == "bread_knife":
        ytip = ye + hb * d.u("tip_height_frac", 0.3, 0.5)
        serr = d.u("serration_depth", 0.0006, 0.001)
        period = d.u("serration_period", 0.004, 0.006)
        xs = np.arange(x0, Lb, period / 6.0)
        xs = np.append(xs, Lb)
        xr = Lb - 0.6 * hb
        ur = np.clip((xs - xr) / (Lb - xr), 0.0, 1.0)
        f = 1.0 - np.sqrt(np.clip(1.0 - ur**2, 0.0, 1.0))
        spine = ys - (ys - ytip) * f
        edge = ye + (ytip - ye) * f
        edge = edge - serr * np.abs(detmath.sin(np.pi * (xs - x0) / period)) * (ur == 0.0)
    elif family == "cleaver":
        ytip = ye + hb * d.u("tip_height_frac", 0.05, 0.15)
        xr = Lb - 0.008
        ur = np.clip((xs - xr) / (Lb - xr), 0.0, 1.0)
        spine = ys - (ys - ytip) * ur
        edge = ye + (ytip - ye) * ur**3
    else:
        ytip = ye + hb * d.u("tip_height_frac", 0.4, 0.6)
        ur = np.clip((u - 0.35) / 0.65, 0.0, 1.0)
        spine = ys - (ys - ytip) * ur**2
        edge = ye + (ytip - ye) * ur**2
    return xs, spine, edge


def _build_knife(family: str, d: Draw) -> Shape:
    m3 = m3d()
    HANDLE, BLADE = 0, 1
    groups: dict = {}
    Lh = d.u("handle_length", 0.09, 0.13)
    hh = d.u("handle_height", 0.014, 0.022)
    th = d.u("handle_thickness", 0.009, min(0.016, hh - 0.002))
    taper = d.u("handle_taper", 0.85, 1.0)
    tb = d.u("blade_thickness", 0.0015, 0.003)
    if family == "chef_knife":
        Lb = d.u("blade_length", 0.15, 0.20)
        hb = d.u("blade_height", 0.035, 0.045)
    elif family == "bread_knife":
        Lb = d.u("blade_length", 0.16, 0.20)
        hb = d.u("blade_height", 0.022, 0.032)
    elif family == "cleaver":
        Lb = d.u("blade_length", 0.12, 0.16)
        hb = d.u("blade_height", 0.04, 0.045)
    else:  # paring
        Lb = d.u("blade_length", 0.10, 0.11)
        hb = d.u("blade_height", 0.02, 0.025)
    ys = hh / 2.0 * d.u("spine_frac", 0.4, 0.95)
    ye = ys - hb
    ty = 0.3 * hh / 2.0
    x0 = 0.003

    xs, spine, edge = _blade_edges(family, d, x0, Lb, hb, ys, ye)
    outline = (
        [(-0.015, -ty), (x0, -ty)]
        + list(zip(xs, edge))
        + list(zip(xs[::-1][1:], spine[::-1][1:]))
        + [(x0, ty), (-0.015, ty)]
    )
    blade = m3.Manifold.extrude(polygon(outline), tb).translate((0.0, 0.0, -tb / 2.0))
    blade = tag(blade, BLADE, groups)

    ell = m3.CrossSection.circle(1.0, 32).scale((hh / 2.0, th / 2.0))
    grip = m3.Manifold.extrude(ell, Lh, 6, 0.0, (taper, taper))
    grip = grip.transform(np.array([[0.0, 0.0, 1.0, -Lh], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]]))
    bl = d.u("butt_length", 0.006, 0.012)
    butt = m3.Manifold.sphere(1.0, SMALL_SEGS).scale((bl, 0.97 * hh / 2.0, 0.97 * th / 2.0))
    butt = butt.translate((-Lh, 0.0, 0.0))
    handle = tag(grip + butt, HANDLE, groups)
    man = handle + blade
    names = ("handle", "blade")

    def label(g, c, n):
        return np.where(g == HANDLE, 0, 1)

    return Shape(man, groups, names, [], label)


# ----------------------------------------------------------------------------------------------
# hat


def _crown_profile(R: float, Hc: float, hv: float, p: float, t: float, n: int = 12) -> list:
    outer = superellipse(R, Hc - hv, p, n, hv)
    inner = superellipse(R - t, Hc - hv - t, p, n, hv)[::-1]
    return [(R - t, 0.0), (R, 0.0)] + [tuple(q) for q in outer] + [tuple(q) for q in inner]


def _build_hat(family: str, d: Draw) -> Shape:
    m3 = m3d()
    CROWN, BRIM, BUTTON = 0, 1, 2
    groups: dict = {}
    width = d.u("crown_width", 0.17, 0.20)
    oval = d.u("oval", 0.88, 0.97)
    R = min(width / oval, 0.21) / 2.0  # front-back half length; side-to-side is ``width``
    oval = width / (2.0 * R)
    t = d.u("shell", 0.0032, 0.0058)
    parts = []
    if family == "baseball_cap":
        Hc = d.u("crown_height", 0.075, 0.1)
        hv = d.u("crown_straight", 0.005, 0.012)
        p = d.u("crown_exponent", 2.0, 2.4)
        Lv = d.u("visor_length", 0.06, 0.08)
        tv = d.u("visor_thickness", 0.003, 0.005)
        Wv = R * d.u("visor_width_frac", 0.75, 0.9)
        droop = d.u("visor_droop_deg", 4.0, 12.0)
        ell = m3.CrossSection.circle(1.0, 96).scale((R + Lv, Wv))
        half = m3.CrossSection.square((R + Lv + 0.01, 2 * Wv + 0.02)).translate((0.0, -Wv - 0.01))
        visor_cs = (ell ^ half) - m3.CrossSection.circle(R - 0.6 * t, 96)
        visor = m3.Manifold.extrude(visor_cs, tv).translate((0.0, 0.0, -0.3 * tv))
        pivot = 0.95 * R
        visor = visor.translate((-pivot, 0.0, 0.0)).rotate((0.0, droop, 0.0)).translate((pivot, 0.0, 0.0))
        parts.append(tag(visor, BRIM, groups))
        rb = d.u("button_radius", 0.005, 0.007)
    elif family == "brimmed_hat":
        Hc = d.u("crown_height", 0.09, 0.12)
        hv = d.u("crown_straight", 0.03, 0.05)
        p = d.u("crown_exponent", 2.5, 4.0)
        w = d.u("brim_width", 0.04, 0.07)
        tbm = d.u("brim_thickness", 0.003, 0.005)
        drop = d.u("brim_droop", -0.01, 0.015)
        r0, r1, zb = R - 0.5 * t, R + w, 0.004
        rs = np.linspace(r0, r1, 8)
        zo = zb - drop * ((rs - r0) / (r1 - r0)) ** 2
        prof = [(r, z) for r, z in zip(rs, zo)] + [(r, z + tbm) for r, z in zip(rs[::-1], zo[::-1])]
        parts.append(tag(lathe(prof), BRIM, groups))
        rb = 0.0
    else:  # beanie
        hcuff = d.u("cuff_height", 0.035, 0.06)
        Hc = d.u("crown_height", 0.10, 0.13)
        hv = hcuff + 0.01
        p = d.u("crown_exponent", 2.0, 2.3)
        tc = d.u("cuff_thickness", 0.004, 0.007)
        prof = [(R - 0.5 * t, -0.002), (R + tc, -0.002), (R + tc, hcuff), (R - 0.5 * t, hcuff)]
        parts.append(tag(lathe(prof), BRIM, groups))
        rb = d.u("button_radius", 0.014, 0.02)
    crown = tag(lathe(_crown_profile(R, Hc, hv, p, t)), CROWN, groups)
    man = crown
    for q in parts:
        man = man + q
    if family == "brimmed_hat":
        # a fedora's crown crease: a ridge along the top that a parallel gripper can pinch from
        # above (the crown's side wall cannot be pinched past the brim and the palm)
        lr = d.u("crease_length", 0.5, 0.7) * R
        tr = d.u("crease_thickness", 0.008, 0.014)
        hr = d.u("crease_height", 0.015, 0.025)
        ridge = m3.Manifold.cube((lr, tr, hr + t), True).translate((0.0, 0.0, Hc - t + 0.5 * (hr + t)))
        man = man + tag(ridge, CROWN, groups)
    if rb > 0:
        if family == "beanie":
            # a pom-pom on a short stalk, high enough that fingers pinching it clear the crown
            lift = rb + 0.008
            stalk = m3.Manifold.cylinder(lift + 0.5 * t, 0.45 * rb, 0.45 * rb, 24).translate((0.0, 0.0, Hc - t))
            button = m3.Manifold.sphere(rb, 32).translate((0.0, 0.0, Hc + lift)) + stalk
        else:
            button = m3.Manifold.sphere(rb, 32).translate((0.0, 0.0, Hc + rb - 0.5 * t))
        man = man + tag(button, BUTTON, groups)
    man = man.scale((1.0, oval, 1.0))
    names = ("crown", "brim", "button")

    def label(g, c, n):
        return g.copy()

    return Shape(man, groups, names, [], label)


# ----------------------------------------------------------------------------------------------
# bowl


def _build_bowl(family: str, d: Draw) -> Shape:
    OUTER, CAVITY, FOOT = 0, 1, 2
    groups: dict = {}
    R = d.u("diameter", 0.12, 0.20) / 2.0
    H = d.u("height", 0.05, 0.09)
    t = d.u("wall", 0.0032, 0.006)
    extra = []
    if family == "hemispherical_bowl":
        rf = R * d.u("base_radius_frac", 0.25, 0.4)
        phi0 = math.asin(rf / R)
        Ho = H / math.cos(phi0)
        ph = np.linspace(phi0, np.pi / 2.0, 16)
        outer = [(0.0, 0.0)] + [(R * math.sin(a), H - Ho * math.cos(a)) for a in ph] + [(0.0, H)]
        Ri, Hi, floor = R - t, Ho - t, t * 1.2
        ratio = (H - floor) / Hi
        phs = np.linspace(math.acos(ratio) if ratio < 1.0 else 0.0, np.pi / 2.0, 16)
        inner = [(Ri * math.sin(a), H - Hi * math.cos(a)) for a in phs]
        z_foot = 0.008
    elif family == "conical_bowl":
        rf = R * d.u("base_radius_frac", 0.35, 0.55)
        L = math.hypot(R - rf, H)
        zz = np.linspace(0.0, H, 10)
        outer = [(0.0, 0.0)] + [(rf + (R - rf) * z / H, z) for z in zz] + [(0.0, H)]
        floor = t * 1.2
        off = t * L / H
        zi = np.linspace(floor, H, 10)
        inner = [(rf + (R - rf) * z / H - off, z) for z in zi]
        z_foot = 0.008
    else:  # footed
        p = d.u("profile_exponent", 2.8, 4.0)
        zf = d.u("foot_height", 0.006, 0.012)
        body = superellipse(R, H - zf, p, 18)
        # superellipse from (R,0) to (0, H-zf); flip to a bowl: z = H - (H - zf) * s
        outer_pts = np.stack([body[:, 0], H - body[:, 1]], axis=1)[::-1]  # from (0, zf) to (R, H)
        outer = [tuple(q) for q in outer_pts] + [(0.0, H)]
        ib = superellipse(R - t, H - zf - t, p, 18)
        inner = [tuple(q) for q in np.stack([ib[:, 0], H - ib[:, 1]], axis=1)[::-1]]
        floor = zf + t

        def zr(pts, r):
            pts = np.asarray(pts)
            return float(np.interp(r, pts[:, 0], pts[:, 1]))

        rfo = R * d.u("foot_radius_frac", 0.32, 0.45)
        wf = d.u("foot_ring_width", 0.004, 0.007)
        ztop = 0.5 * (zr(outer_pts, rfo) + zr(inner, rfo - wf))
        ring = [(rfo - wf, 0.0), (rfo, 0.0), (rfo, ztop), (rfo - wf, ztop)]
        extra.append(tag(lathe(ring), FOOT, groups))
        z_foot = zf + 0.003
    inner = [tuple(q) for q in inner]
    cavity = [(0.0, inner[0][1])] + inner + [(inner[-1][0], H + 0.01), (0.0, H + 0.01)]
    man = tag(lathe(outer), OUTER, groups)
    for q in extra:
        man = man + q
    man = man - tag(lathe(cavity), CAVITY, groups)
    top = H - BOWL_RIM_BAND
    names = ("rim", "wall", "inner", "foot")

    def label(g, c, n):
        z = zeff(c, n)
        lab = np.full(len(g), 1)
        lab[(g == OUTER) & (z < z_foot)] = 3
        lab[g == FOOT] = 3
        lab[g == CAVITY] = 2
        lab[z > top] = 0
        return lab

    return Shape(man, groups, names, [top, z_foot], label)


# ----------------------------------------------------------------------------------------------
# scissors


def _build_scissors(family: str, d: Draw) -> Shape:
    m3 = m3d()
    LOOP, PIVOT, BLADE = 0, 1, 2
    groups: dict = {}
    if family == "office_scissors":
        Lb = d.u("blade_length", 0.06, 0.08)
        wb = d.u("blade_width", 0.012, 0.018)
        tb = d.u("blade_thickness", 0.0015, 0.0025)
        stretch = 1.0
    elif family == "long_scissors":
        Lb = d.u("blade_length", 0.085, 0.10)
        wb = d.u("blade_width", 0.009, 0.013)
        tb = d.u("blade_thickness", 0.0015, 0.0025)
        stretch = 1.0
    else:  # kitchen, asymmetric loops
        Lb = d.u("blade_length", 0.07, 0.09)
        wb = d.u("blade_width", 0.014, 0.02)
        tb = d.u("blade_thickness", 0.0022, 0.003)
        stretch = d.u("loop_stretch", 1.3, 1.6)
    rt = d.u("loop_tube", 0.005, 0.009) / 2.0
    rh = d.u("loop_hole", 0.015, 0.025) / 2.0
    xl = d.u("loop_distance", 0.045, 0.065)
    gap = d.u("loop_gap", 0.004, 0.008)
    alpha = d.u("opening_deg", 0.0, 20.0)
    rp = d.u("pivot_radius", 0.004, 0.0065)
    hp = d.u("pivot_height", 0.0015, 0.003)
    ws = 2.0 * rt * d.u("shank_width_frac", 0.8, 1.2)
    Rl = rh + rt
    ov = 0.0002
    ts = tb + 0.0008

    # blade: spine on +y, cutting edge towards -y, tip at (Lb, 0)
    xs = np.concatenate([[-0.008], np.linspace(0.0, Lb, 24)])
    xp = np.clip(xs / Lb, 0.0, 1.0)
    w = wb * (1.0 - 0.55 * xp) * np.sqrt(np.clip(1.0 - xp**4, 0.0, 1.0))
    blade_pts = list(zip(xs, -0.35 * w)) + list(zip(xs[::-1], 0.65 * w[::-1]))
    blade = m3.Manifold.extrude(polygon(blade_pts), tb)
    blade = tag(blade, BLADE, groups)

    def half(sx: float):
        # loop below the axis: opening rotates the loop away from the other one
        half_y = Rl + rt
        yl = half_y + gap / 2.0
        c = np.array([-xl - (sx - 1.0) * Rl, -yl])
        u = -c / np.linalg.norm(c)
        rho = 1.0 / math.hypot(u[0] / (sx * Rl), u[1] / Rl)  # ring centre line along u
        p1 = c + (rho + 0.3 * rt) * u
        shank_cs = m3.CrossSection.batch_hull(
            [m3.CrossSection.circle(ws / 2.0, 20), m3.CrossSection.circle(ws / 2.0, 20).translate(tuple(p1))]
        )
        shank = m3.Manifold.extrude(shank_cs, ts).translate((0.0, 0.0, -0.0004))
        ring = torus(Rl, rt, 48, 16).scale((sx, 1.0, 1.0)).translate((c[0], c[1], tb / 2.0))
        return tag(shank + ring, LOOP, groups)

    a = alpha / 2.0
    half_a = (blade + half(1.0)).rotate((0.0, 0.0, a))
    half_b = (blade + half(stretch)).rotate((0.0, 0.0, a)).mirror((0.0, 1.0, 0.0))
    half_b = half_b.translate((0.0, 0.0, tb - ov))
    z_top = 2 * tb - ov
    head = m3.Manifold.cylinder(hp + 0.0002, rp, 0.85 * rp, 32).translate((0.0, 0.0, z_top - 0.0002))
    nut = m3.Manifold.cylinder(0.001, 0.8 * rp, 0.8 * rp, 32).translate((0.0, 0.0, -0.0008))
    pivot = tag(head + nut, PIVOT, groups)
    man = half_a + half_b + pivot
    names = ("loop", "pivot", "blade")

    def label(g, c, n):
        return g.copy()

    return Shape(man, groups, names, [], label)


BUILDERS: dict[str, Callable[[str, Draw], Shape]] = {
    "mug": _build_mug,
    "bottle": _build_bottle,
    "knife": _build_knife,
    "hat": _build_hat,
    "bowl": _build_bowl,
    "scissors": _build_scissors,
}
