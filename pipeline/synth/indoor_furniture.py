"""Furniture of the indoor world, composed of boxes and cylinders (:mod:`pipeline.synth.meshes`); pure numpy.

Each piece is built in a local frame whose origin is the centre of its footprint on the floor, z up, front
towards +y, metres (:class:`Item`); :mod:`pipeline.synth.indoor_rooms` turns and places it against a wall
(back to the wall) or free in a room. Every piece lies within its footprint (handles and duvets overhang it by
at most 3 cm) and stands on z = 0.
"""

from __future__ import annotations

from typing import NamedTuple, Optional

import numpy as np

from pipeline.synth import meshes as M
from pipeline.synth.indoor_scene import IndoorMaterial as Mat
from pipeline.synth.meshes import Mesh


# ----------------------------------------------------------------------------------------- parts
class Item(NamedTuple):
    """A piece of furniture in its local frame: footprint [-w/2, w/2] x [-d/2, d/2] [m], front towards +y,
    ``height_m`` its top."""

    mesh: Mesh
    w: float
    d: float
    height_m: float


def box_part(x0, y0, z0, x1, y1, z1, mat: Mat, color, param: int = 0, bottom: bool = False) -> Mesh:
    """The box [x0, x1] x [y0, y1] x [z0, z1] [m] in one material and colour, its texture laid out from (x0, y0, z0)
    (without its bottom face unless ``bottom``)."""
    V, F = M.box(x0, y0, z0, x1, y1, z1, bottom=bottom)
    return M.part(V, F, mat, color, param=param, origin=(x0, y0, z0))


def cylinder_part(x, y, r, z0, z1, mat: Mat, color, sides: int = 16, r_top: Optional[float] = None) -> Mesh:
    """An upright cylinder (a cone frustum with ``r_top``) of radius ``r`` [m] about (x, y), from z0 to z1, capped
    on top."""
    V, F = M.cylinder(r, z0, z1, sides=sides, radius_top=r_top)
    return M.part(V + [x, y, 0.0], F, mat, color, origin=(x, y, z0))


WALL_PAINTS = ((0.92, 0.9, 0.85), (0.88, 0.84, 0.74), (0.8, 0.82, 0.84), (0.72, 0.8, 0.86), (0.76, 0.84, 0.74),
               (0.93, 0.87, 0.7), (0.86, 0.76, 0.72), (0.95, 0.95, 0.95))
WOODS = ((1.35, 1.3, 1.25), (1.0, 1.0, 1.0), (0.75, 0.7, 0.65), (0.5, 0.45, 0.42), (1.25, 1.05, 0.85))
FABRICS = ((0.55, 0.12, 0.1), (0.2, 0.3, 0.55), (0.35, 0.4, 0.3), (0.6, 0.55, 0.45), (0.25, 0.25, 0.27),
           (0.75, 0.7, 0.6), (0.5, 0.3, 0.45), (0.15, 0.35, 0.4), (0.8, 0.6, 0.25))
LINENS = ((0.95, 0.95, 0.93), (0.85, 0.88, 0.95), (0.9, 0.85, 0.8), (0.75, 0.8, 0.75))
BOOKS = ((0.6, 0.1, 0.08), (0.1, 0.2, 0.5), (0.1, 0.35, 0.15), (0.85, 0.8, 0.65), (0.15, 0.15, 0.15),
         (0.8, 0.55, 0.1), (0.45, 0.25, 0.1), (0.9, 0.9, 0.88), (0.3, 0.1, 0.35), (0.2, 0.5, 0.6))
WHITE = (0.9, 0.9, 0.88)


def pick_colour(rng: np.random.Generator, palette, jitter: float = 0.06) -> np.ndarray:
    """One colour of ``palette`` (linear RGB multipliers), each channel scaled by 1 +- ``jitter``."""
    c = np.asarray(palette[int(rng.integers(len(palette)))], np.float64)
    return c * rng.uniform(1 - jitter, 1 + jitter, 3)


def fabric_print(rng: np.random.Generator) -> int:
    """A fabric's print (``param`` of a FABRIC triangle): none half the time, else stripes, a check or dots."""
    return 0 if rng.random() < 0.5 else int(rng.integers(1, 4))


def furniture_surface(rng: np.random.Generator) -> tuple[Mat, np.ndarray]:
    """A furniture surface: wood of some tone, or painted (white or a colour)."""
    if rng.random() < 0.7:
        return Mat.WOOD, pick_colour(rng, WOODS)
    return Mat.PAINT, pick_colour(rng, ((0.92, 0.92, 0.9), (0.25, 0.25, 0.27), (0.6, 0.62, 0.65), (0.5, 0.55, 0.45)))


# ----------------------------------------------------------------------------------------- furniture
def table(rng: np.random.Generator, w: float, d: float, h: float, clutter: bool = True) -> Item:
    """Four legs and a top."""
    mat, col = furniture_surface(rng)
    t, s = rng.uniform(0.025, 0.05), rng.uniform(0.04, 0.07)
    parts = [box_part(-w / 2, -d / 2, h - t, w / 2, d / 2, h, mat, col, bottom=True)]
    metal = rng.random() < 0.3
    for sx in (-1, 1):
        for sy in (-1, 1):
            x, y = sx * (w / 2 - 0.04 - s / 2), sy * (d / 2 - 0.04 - s / 2)
            if metal:
                parts.append(cylinder_part(x, y, s / 2, 0.0, h - t, Mat.METAL, (0.9, 0.9, 0.9), sides=8))
            else:
                parts.append(box_part(x - s / 2, y - s / 2, 0.0, x + s / 2, y + s / 2, h - t, mat, col))
    if clutter:
        parts += _clutter(rng, w, d, h)
    return Item(M.concat(parts), w, d, h)


def _clutter(rng: np.random.Generator, w: float, d: float, z: float) -> list[Mesh]:
    """A few things on a top at height ``z`` within [-w/2, w/2] x [-d/2, d/2]: books, a vase, a box, a cup."""
    out = []
    for _ in range(int(rng.integers(0, 4))):
        x, y = rng.uniform(-w / 2 + 0.15, w / 2 - 0.15), rng.uniform(-d / 2 + 0.12, d / 2 - 0.12)
        kind = rng.integers(4)
        if kind == 0:  # a stack of books lying flat
            zz = z
            for _ in range(int(rng.integers(1, 4))):
                a, b, c = rng.uniform(0.15, 0.25), rng.uniform(0.11, 0.17), rng.uniform(0.02, 0.05)
                out.append(box_part(x - a / 2, y - b / 2, zz, x + a / 2, y + b / 2, zz + c, Mat.BOOK, pick_colour(rng, BOOKS)))
                zz += c
        elif kind == 1:  # a vase or a bottle
            r, h = rng.uniform(0.04, 0.09), rng.uniform(0.15, 0.35)
            out.append(cylinder_part(x, y, r, z, z + h, Mat.PLASTIC, pick_colour(rng, BOOKS), r_top=r * rng.uniform(0.5, 1.1)))
        elif kind == 2:  # a box
            a, b, c = rng.uniform(0.1, 0.3, 3)
            out.append(box_part(x - a / 2, y - b / 2, z, x + a / 2, y + b / 2, z + c * 0.6, Mat.FABRIC, pick_colour(rng, FABRICS),
                            fabric_print(rng)))
        else:  # a cup
            out.append(cylinder_part(x, y, 0.04, z, z + 0.1, Mat.PLASTIC, pick_colour(rng, LINENS), sides=10))
    return out


def chair(rng: np.random.Generator, seat_col=None) -> Item:
    """Four legs, a seat at 0.45 m and a back at -y."""
    mat, col = furniture_surface(rng)
    s, hs, leg = rng.uniform(0.4, 0.48), rng.uniform(0.43, 0.48), rng.uniform(0.03, 0.045)
    top = hs + rng.uniform(0.35, 0.5)
    seat_mat, seat = (Mat.FABRIC, seat_col) if seat_col is not None else (mat, col)
    parts = [box_part(-s / 2, -s / 2, hs - 0.05, s / 2, s / 2, hs, seat_mat, seat, bottom=True)]
    for sx in (-1, 1):
        for sy in (-1, 1):
            x, y = sx * (s / 2 - leg), sy * (s / 2 - leg)
            z1 = top if sy < 0 else hs - 0.05
            parts.append(box_part(x - leg / 2, y - leg / 2, 0.0, x + leg / 2, y + leg / 2, z1, mat, col))
    parts.append(box_part(-s / 2, -s / 2 + leg / 2 - 0.01, top - 0.18, s / 2, -s / 2 + leg / 2 + 0.01, top, mat, col))
    return Item(M.concat(parts), s, s, top)


def bookshelf(rng: np.random.Generator, w: float, h: float) -> Item:
    """Sides, shelves and a back panel, the shelves filled with books (spines to the front) and a few boxes."""
    mat, col = furniture_surface(rng)
    d, t = rng.uniform(0.28, 0.4), 0.02
    parts = [box_part(-w / 2, -d / 2, 0, -w / 2 + t, d / 2, h, mat, col), box_part(w / 2 - t, -d / 2, 0, w / 2, d / 2, h, mat, col),
             box_part(-w / 2, -d / 2, 0, w / 2, -d / 2 + 0.01, h, mat, col), box_part(-w / 2, -d / 2, h - t, w / 2, d / 2, h, mat, col),
             box_part(-w / 2, -d / 2, 0, w / 2, d / 2, 0.07, mat, col)]
    n = max(int((h - 0.1) // rng.uniform(0.3, 0.38)), 2)
    levels = np.linspace(0.07, h - t, n + 1)
    for z0, z1 in zip(levels[:-1], levels[1:]):
        if z0 > 0.07:
            parts.append(box_part(-w / 2 + t, -d / 2, z0 - t, w / 2 - t, d / 2, z0, mat, col))
        x = -w / 2 + t + rng.uniform(0, 0.05)
        while x < w / 2 - t - 0.06:
            if rng.random() < 0.1:  # a gap or a box
                gap = rng.uniform(0.05, 0.2)
                if rng.random() < 0.5 and x + gap < w / 2 - t:
                    parts.append(box_part(x, -d / 2 + 0.02, z0, x + gap, d / 2 - 0.03, z0 + (z1 - z0) * 0.5, Mat.FABRIC,
                                      pick_colour(rng, FABRICS)))
                x += gap
                continue
            bw = rng.uniform(0.015, 0.06)
            bh = min(rng.uniform(0.6, 0.92) * (z1 - z0 - t), 0.38)
            bd = min(rng.uniform(0.14, 0.26), d - 0.03)
            front = d / 2 - rng.uniform(0.0, 0.04)
            parts.append(box_part(x, front - bd, z0, min(x + bw, w / 2 - t), front, z0 + bh, Mat.BOOK, pick_colour(rng, BOOKS, 0.15)))
            x += bw + (0.002 if rng.random() < 0.8 else rng.uniform(0.005, 0.02))
    return Item(M.concat(parts), w, d, h)


def cabinet(rng: np.random.Generator, w: float, d: float, h: float, drawers: bool = False, top: bool = True) -> Item:
    """A body on a recessed plinth, doors (or drawers) with gaps between them and handles."""
    mat, col = furniture_surface(rng)
    plinth = 0.06 if h > 0.4 else 0.02
    parts = [box_part(-w / 2, -d / 2, plinth, w / 2, d / 2 - 0.02, h, mat, col),
             box_part(-w / 2 + 0.03, -d / 2, 0, w / 2 - 0.03, d / 2 - 0.05, plinth, Mat.PLASTIC, (0.1, 0.1, 0.1))]
    handle = (Mat.METAL, (0.9, 0.9, 0.9)) if rng.random() < 0.7 else (Mat.PLASTIC, (0.1, 0.1, 0.1))
    y0, y1 = d / 2 - 0.02, d / 2
    if drawers:
        rows = max(int(round((h - plinth) / rng.uniform(0.18, 0.3))), 1)
        edges = np.linspace(plinth, h, rows + 1)
        for z0, z1 in zip(edges[:-1], edges[1:]):
            parts.append(box_part(-w / 2 + 0.003, y0, z0 + 0.003, w / 2 - 0.003, y1, z1 - 0.003, mat, col))
            zc = (z0 + z1) / 2 + (z1 - z0) * 0.15
            parts.append(box_part(-0.07, y1, zc - 0.008, 0.07, y1 + 0.02, zc + 0.008, *handle))
    else:
        cols = max(int(round(w / rng.uniform(0.4, 0.6))), 1)
        edges = np.linspace(-w / 2, w / 2, cols + 1)
        for k, (x0, x1) in enumerate(zip(edges[:-1], edges[1:])):
            parts.append(box_part(x0 + 0.003, y0, plinth + 0.003, x1 - 0.003, y1, h - 0.003, mat, col))
            hx = x1 - 0.05 if k % 2 == 0 else x0 + 0.05
            zc = min(h - 0.15, 1.1) if h > 1.2 else h - 0.1
            parts.append(box_part(hx - 0.008, y1, zc - 0.08, hx + 0.008, y1 + 0.02, zc + 0.08, *handle))
    if top and h < 1.2:
        parts += _clutter(rng, w, d, h)
    return Item(M.concat(parts), w, d, h)


def bed(rng: np.random.Generator) -> Item:
    """Frame, mattress, duvet and pillows, a headboard at -y (against the wall)."""
    w, d = rng.choice([0.95, 1.45, 1.65, 1.85]), rng.uniform(2.0, 2.15)
    mat, col = furniture_surface(rng)
    linen, duvet = pick_colour(rng, LINENS), pick_colour(rng, FABRICS + LINENS)
    parts = [box_part(-w / 2, -d / 2, 0.05, w / 2, d / 2, 0.32, mat, col),
             box_part(-w / 2 + 0.02, -d / 2 + 0.06, 0.32, w / 2 - 0.02, d / 2 - 0.02, 0.52, Mat.FABRIC, linen),
             box_part(-w / 2 - 0.02, -d / 2 + 0.6, 0.3, w / 2 + 0.02, d / 2 + 0.02, 0.56, Mat.FABRIC, duvet, fabric_print(rng)),
             box_part(-w / 2 - 0.03, -d / 2, 0.0, w / 2 + 0.03, -d / 2 + 0.06, rng.uniform(0.85, 1.15), mat, col)]
    n_p = 1 if w < 1.2 else 2
    for k in range(n_p):
        x0 = -w / 2 + 0.08 + k * (w - 0.16) / n_p
        parts.append(box_part(x0, -d / 2 + 0.1, 0.52, x0 + (w - 0.16) / n_p - 0.04, -d / 2 + 0.5, 0.64, Mat.FABRIC, linen,
                          fabric_print(rng)))
    return Item(M.concat(parts), w, d, 1.0)


def sofa(rng: np.random.Generator, seats: int) -> Item:
    """Base, back, arms and seat cushions (``seats`` of them), all upholstered."""
    seat_w = rng.uniform(0.55, 0.7)
    arm, d = rng.uniform(0.12, 0.22), rng.uniform(0.82, 0.95)
    w = seats * seat_w + 2 * arm
    col = pick_colour(rng, FABRICS)
    parts = [box_part(-w / 2, -d / 2, 0.08, w / 2, d / 2, 0.4, Mat.FABRIC, col),
             box_part(-w / 2, -d / 2, 0.4, w / 2, -d / 2 + 0.22, rng.uniform(0.78, 0.9), Mat.FABRIC, col)]
    arm_h = rng.uniform(0.55, 0.66)
    for sx in (-1, 1):
        parts.append(box_part(sx * w / 2 - (arm if sx > 0 else 0), -d / 2, 0.08, sx * w / 2 + (arm if sx < 0 else 0), d / 2,
                          arm_h, Mat.FABRIC, col * 0.95))
        for sy in (-1, 1):
            parts.append(box_part(sx * (w / 2 - 0.06) - 0.02, sy * (d / 2 - 0.06) - 0.02, 0, sx * (w / 2 - 0.06) + 0.02,
                              sy * (d / 2 - 0.06) + 0.02, 0.08, Mat.WOOD, (0.5, 0.45, 0.42)))
    for k in range(seats):
        x0 = -w / 2 + arm + k * seat_w
        parts.append(box_part(x0 + 0.01, -d / 2 + 0.22, 0.4, x0 + seat_w - 0.01, d / 2 - 0.02, 0.53, Mat.FABRIC, col * 1.05))
        if rng.random() < 0.4:  # a cushion
            parts.append(box_part(x0 + 0.1, -d / 2 + 0.22, 0.53, x0 + 0.5, -d / 2 + 0.36, 0.9, Mat.FABRIC, pick_colour(rng, FABRICS),
                              fabric_print(rng)))
    return Item(M.concat(parts), w, d, 0.9)


def tv_stand(rng: np.random.Generator, w: float) -> Item:
    """A low cabinet with a flat screen on a foot."""
    base = cabinet(rng, w, 0.42, rng.uniform(0.42, 0.55), drawers=rng.random() < 0.5, top=False)
    h = base.height_m
    tw = min(w - 0.1, rng.uniform(0.9, 1.4))
    th = tw * 0.58
    parts = [base.mesh, box_part(-0.12, -0.1, h, 0.12, 0.05, h + 0.02, Mat.PLASTIC, (0.05, 0.05, 0.05)),
             box_part(-0.03, -0.06, h, 0.03, -0.02, h + 0.12, Mat.PLASTIC, (0.05, 0.05, 0.05)),
             box_part(-tw / 2, -0.08, h + 0.08, tw / 2, -0.03, h + 0.08 + th, Mat.PLASTIC, (0.04, 0.04, 0.04)),
             box_part(-tw / 2 + 0.015, -0.03, h + 0.095, tw / 2 - 0.015, -0.028, h + 0.065 + th, Mat.SCREEN, (0.02, 0.025, 0.03))]
    return Item(M.concat(parts), w, 0.42, h + 0.08 + th)


def desk(rng: np.random.Generator) -> Item:
    """A table with a drawer unit, a monitor, a keyboard and a chair pulled out in front (+y)."""
    w, d = rng.uniform(1.1, 1.6), rng.uniform(0.6, 0.8)
    top = table(rng, w, d, rng.uniform(0.72, 0.76), clutter=False)
    h = top.height_m
    parts = [top.mesh]
    if rng.random() < 0.7:
        dr = cabinet(rng, 0.4, d - 0.1, h - 0.06, drawers=True, top=False).mesh
        parts.append(dr.transformed(np.eye(3), [(w / 2 - 0.28) * rng.choice([-1, 1]), 0, 0]))
    mw = rng.uniform(0.45, 0.65)
    mh = mw * 0.6
    y = -d / 2 + 0.2
    parts += [box_part(-0.1, y - 0.08, h, 0.1, y + 0.08, h + 0.015, Mat.PLASTIC, (0.08, 0.08, 0.08)),
              box_part(-0.025, y - 0.03, h, 0.025, y, h + 0.15, Mat.PLASTIC, (0.08, 0.08, 0.08)),
              box_part(-mw / 2, y, h + 0.1, mw / 2, y + 0.04, h + 0.1 + mh, Mat.PLASTIC, (0.06, 0.06, 0.06)),
              box_part(-mw / 2 + 0.01, y + 0.04, h + 0.11, mw / 2 - 0.01, y + 0.042, h + 0.09 + mh, Mat.SCREEN,
                   (0.03, 0.04, 0.05)),
              box_part(-0.22, y + 0.2, h, 0.22, y + 0.35, h + 0.02, Mat.PLASTIC, pick_colour(rng, ((0.08, 0.08, 0.08), WHITE)))]
    parts += _clutter(rng, w * 0.8, d * 0.6, h)[:2]
    c = chair(rng, pick_colour(rng, FABRICS) if rng.random() < 0.6 else None)
    parts.append(c.mesh.transformed(M.rot_z(np.pi + rng.normal(0, 0.2)), [rng.uniform(-0.1, 0.1), d / 2 + 0.15, 0]))
    # desk and chair together span y in [-d/2, d/2 + 0.6]: centre that on the footprint
    return Item(M.concat(parts).transformed(np.eye(3), [0.0, -0.3, 0.0]), w, d + 0.6, h + 0.1 + mh)


def kitchen_run(rng: np.random.Generator, w: float, H: float) -> Item:
    """Base cabinets under a stone worktop with a sink, wall cabinets above, a fridge at one end."""
    d = 0.62
    parts = []
    fridge_w = 0.6 if w > 1.8 else 0.0
    x0 = -w / 2 + fridge_w
    edges = np.linspace(x0, w / 2, max(int(round((w / 2 - x0) / 0.6)), 1) + 1)
    col = pick_colour(rng, ((0.92, 0.92, 0.9), (0.3, 0.35, 0.4), (0.55, 0.6, 0.5))) if rng.random() < 0.5 else None
    for a, b in zip(edges[:-1], edges[1:]):
        unit = cabinet(rng, b - a, d - 0.02, 0.86, drawers=rng.random() < 0.3, top=False).mesh
        if col is not None:  # one colour for the whole run
            unit = Mesh(unit.vertices, unit.triangles, np.where(unit.material == Mat.WOOD, Mat.PAINT, unit.material).astype(np.uint8),
                        unit.instance, np.where((unit.material == Mat.WOOD)[:, None], col, unit.color).astype(np.float32),
                        unit.param, unit.tex_origin, unit.tex_u, unit.tex_v)
        parts.append(unit.transformed(np.eye(3), [(a + b) / 2, -0.01, 0]))
        if H - 0.1 > 2.2 and rng.random() < 0.85:
            top_unit = cabinet(rng, b - a, 0.34, 0.7, top=False).mesh
            parts.append(top_unit.transformed(np.eye(3), [(a + b) / 2, -d / 2 + 0.17 - 0.01 + 0.0, 1.45]))
    stone = pick_colour(rng, ((0.9, 0.9, 0.9), (0.35, 0.35, 0.38), (0.8, 0.7, 0.6)))
    parts.append(box_part(x0, -d / 2, 0.86, w / 2, d / 2 + 0.02, 0.9, Mat.STONE, stone, bottom=True))
    sx = rng.uniform(x0 + 0.4, w / 2 - 0.4)
    parts.append(box_part(sx - 0.3, -0.15, 0.9, sx + 0.3, 0.22, 0.902, Mat.METAL, (0.85, 0.85, 0.88)))
    parts.append(cylinder_part(sx, -0.22, 0.015, 0.9, 1.2, Mat.METAL, (0.9, 0.9, 0.9), sides=8))
    if fridge_w:
        parts.append(box_part(-w / 2, -d / 2, 0, -w / 2 + fridge_w - 0.01, d / 2, 1.85, Mat.PLASTIC, (0.85, 0.86, 0.86)))
        parts.append(box_part(-w / 2 + 0.05, d / 2, 1.0, -w / 2 + 0.07, d / 2 + 0.03, 1.5, Mat.METAL, (0.9, 0.9, 0.9)))
    return Item(M.concat(parts), w, d + 0.02, 2.15 if H - 0.1 > 2.2 else 1.85)


def plant(rng: np.random.Generator) -> Item:
    """A pot and a few overlapping balls of leaves."""
    r, ph = rng.uniform(0.12, 0.2), rng.uniform(0.2, 0.4)
    parts = [cylinder_part(0, 0, r, 0, ph, Mat.PLASTIC, pick_colour(rng, ((0.6, 0.3, 0.15), (0.85, 0.85, 0.82), (0.2, 0.2, 0.2))),
                  r_top=r * 1.15)]
    size = rng.uniform(0.25, 0.45)
    V0, F0 = M.icosphere(1)
    top = ph
    for _ in range(int(rng.integers(2, 4))):
        c = np.array([rng.normal(0, 0.06), rng.normal(0, 0.06), ph + size * rng.uniform(0.6, 1.3)])
        s = size * rng.uniform(0.6, 0.9)
        parts.append(M.part(V0 * s + c, F0, Mat.LEAVES, (1.0, 1.0, 1.0), origin=c))
        top = max(top, c[2] + s)
    mesh = M.concat(parts)
    lo, hi = mesh.bounds()
    reach = float(max(-lo[0], -lo[1], hi[0], hi[1]))
    return Item(mesh, 2 * reach, 2 * reach, top)


def floor_lamp(rng: np.random.Generator) -> Item:
    """Base, pole and a shade (not lit)."""
    h = rng.uniform(1.4, 1.7)
    shade = pick_colour(rng, LINENS)
    parts = [cylinder_part(0, 0, 0.15, 0, 0.03, Mat.METAL, (0.3, 0.3, 0.3)), cylinder_part(0, 0, 0.012, 0.03, h - 0.2, Mat.METAL, (0.8, 0.8, 0.8), 8),
             cylinder_part(0, 0, 0.22, h - 0.3, h, Mat.FABRIC, shade, r_top=0.15)]
    return Item(M.concat(parts), 0.44, 0.44, h)


def rug(rng: np.random.Generator, w: float, d: float) -> Item:
    """A rug 8 mm thick with one of the patterned tiles."""
    m = box_part(-w / 2, -d / 2, 0, w / 2, d / 2, 0.008, Mat.RUG, pick_colour(rng, FABRICS + LINENS, 0.1),
             param=int(rng.integers(64)))
    return Item(m, w, d, 0.008)
