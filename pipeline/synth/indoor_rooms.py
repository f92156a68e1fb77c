"""The indoor world's rooms: shell, door, window, furniture, pictures and ceiling lights; pure numpy, no I/O.

A room is a function of (seed, room index) (:func:`build_room`), in the frame of
:mod:`pipeline.synth.indoor_scene`. Walls, floor and ceiling are slabs 0.1 m thick that overlap at the corners,
so the shell has no crack a ray could leave by. W <= 6 m, L <= 6.5 m and H <= 3 m keep every surface within
the room's diagonal (< 9.4 m) of a camera inside it, below NYUv2's 10 m cap.
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from pipeline.synth import meshes as M
from pipeline.synth.indoor_furniture import (
    FABRICS,
    LINENS,
    WALL_PAINTS,
    WHITE,
    WOODS,
    Item,
    bed,
    bookshelf,
    box_part,
    cabinet,
    chair,
    cylinder_part,
    desk,
    fabric_print,
    floor_lamp,
    furniture_surface,
    kitchen_run,
    pick_colour,
    plant,
    rug,
    sofa,
    table,
    tv_stand,
)
from pipeline.synth.indoor_scene import IndoorMaterial as Mat
from pipeline.synth.indoor_scene import Light, Room, room_rng
from pipeline.synth.meshes import Mesh

MAX_ROOM_M = (6.0, 6.5, 3.0)
"""Largest width, length and height [m] of a room."""


# ----------------------------------------------------------------------------------------- the room
WALL_NORMALS = np.array([[0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 0.0]])
"""Inward normals of the walls: 0 at y = 0, 1 at x = W, 2 at y = L, 3 at x = 0."""


class _Builder:
    """Collects a room's parts and what stands on its floor (used by :func:`build_room` only)."""

    def __init__(self, rng: np.random.Generator, kind: str, size: tuple[float, float, float]):
        self.rng, self.kind = rng, kind
        self.W, self.L, self.H = size
        self.parts: list[Mesh] = []
        self.footprints: list[tuple[float, float, float, float]] = []
        self.reserved: list[tuple[float, float, float, float]] = []  # floor kept clear (in front of the door)
        self.spans: list[tuple[int, float, float, float, float]] = []  # (wall, s0, s1, z0, z1) of openings, pictures
        self.tall: list[tuple[int, float, float, float]] = []  # (wall, s0, s1, height) of what stands at a wall
        self.instance = 0

    def wall_length(self, wall: int) -> float:
        return self.W if wall % 2 == 0 else self.L

    def wall_point(self, wall: int, s: float) -> np.ndarray:
        """Floor point ``s`` [m] along ``wall`` (from the corner with the smaller coordinate)."""
        return np.array([[s, 0.0], [self.W, s], [s, self.L], [0.0, s]][wall])

    def add(self, mesh: Mesh, yaw: float, xy, footprint=None) -> None:
        self.instance += 1
        self.parts.append(mesh.with_instance(self.instance).transformed(M.rot_z(yaw), [xy[0], xy[1], 0.0]))
        if footprint is not None:
            self.footprints.append(tuple(float(v) for v in footprint))

    def is_free(self, fp, clearance: float = 0.05) -> bool:
        x0, y0, x1, y1 = fp
        if x0 < -1e-9 or y0 < -1e-9 or x1 > self.W + 1e-9 or y1 > self.L + 1e-9:
            return False
        return not any(x0 < b[2] + clearance and b[0] < x1 + clearance and y0 < b[3] + clearance and b[1] < y1 + clearance
                       for b in self.footprints + self.reserved)

    def against_wall(self, item: Item, wall: Optional[int] = None, s: Optional[float] = None, tries: int = 40,
                     gap: float = 0.01) -> Optional[tuple[int, float]]:
        """Place ``item`` with its back to a wall (random one, random place unless given); None when no free
        place was found. Returns (wall, s) of its centre."""
        for _ in range(tries if s is None else 1):
            wl = int(self.rng.integers(4)) if wall is None else wall
            length = self.wall_length(wl)
            if item.w > length - 0.1:
                continue
            sc = self.rng.uniform(item.w / 2 + 0.05, length - item.w / 2 - 0.05) if s is None else s
            n = WALL_NORMALS[wl]
            c = self.wall_point(wl, sc) + n * (item.d / 2 + gap)
            hw, hd = (item.w / 2, item.d / 2) if wl % 2 == 0 else (item.d / 2, item.w / 2)
            fp = (c[0] - hw, c[1] - hd, c[0] + hw, c[1] + hd)
            s0, s1 = sc - item.w / 2, sc + item.w / 2
            blocked = any(w == wl and s0 < b1 and b0 < s1 and item.height_m > z0 for w, b0, b1, z0, _ in self.spans)
            if self.is_free(fp) and not blocked:
                self.add(item.mesh, float(np.arctan2(-n[0], n[1])), c, fp)
                self.tall.append((wl, s0, s1, item.height_m))
                return wl, sc
        return None

    def free_standing(self, item: Item, yaw_quarter: Optional[int] = None, near=None, tries: int = 60,
                      spread: float = 0.8, clearance: float = 0.05, flat: bool = False) -> bool:
        """Place ``item`` free in the room (turned by a multiple of 90 deg; near a point when given). A ``flat``
        item (a rug) only has to lie inside the room; it blocks nothing."""
        for _ in range(tries):
            q = int(self.rng.integers(4)) if yaw_quarter is None else yaw_quarter
            hw, hd = (item.w / 2, item.d / 2) if q % 2 == 0 else (item.d / 2, item.w / 2)
            if near is None:
                c = self.rng.uniform([hw + 0.3, hd + 0.3], [max(self.W - hw - 0.3, hw + 0.3), max(self.L - hd - 0.3, hd + 0.3)])
            else:
                c = np.asarray(near, float) + self.rng.normal(0, spread * 0.3, 2)
            fp = (c[0] - hw, c[1] - hd, c[0] + hw, c[1] + hd)
            if flat and fp[0] >= 0.02 and fp[1] >= 0.02 and fp[2] <= self.W - 0.02 and fp[3] <= self.L - 0.02:
                self.add(item.mesh, q * np.pi / 2, c)
                return True
            if not flat and self.is_free(fp, clearance):
                self.add(item.mesh, q * np.pi / 2, c, fp)
                return True
        return False

    def picture(self, wall: int) -> None:
        """A framed painting (or a mirror-less poster) on ``wall`` where nothing tall stands and no opening is."""
        rng = self.rng
        w, h = rng.uniform(0.35, 1.1), rng.uniform(0.3, 0.9)
        length = self.wall_length(wall)
        if w > length - 0.6:
            return
        for _ in range(10):
            s = rng.uniform(0.3 + w / 2, length - 0.3 - w / 2)
            z0 = rng.uniform(1.15, 1.6) - h / 2
            z1 = z0 + h
            if z1 > self.H - 0.15:
                continue
            s0, s1 = s - w / 2, s + w / 2
            if any(wl == wall and s0 < b1 + 0.1 and b0 < s1 + 0.1 and z0 < c1 and c0 < z1 for wl, b0, b1, c0, c1 in self.spans):
                continue
            if any(wl == wall and s0 < b1 and b0 < s1 and z0 < ht + 0.1 for wl, b0, b1, ht in self.tall):
                continue
            fr = pick_colour(rng, WOODS + ((0.1, 0.1, 0.1), WHITE))
            fw = rng.uniform(0.02, 0.05)
            parts = [box_part(-w / 2, 0.0, z0, w / 2, 0.015, z1, Mat.PAINTING, (1.0, 1.0, 1.0), param=int(rng.integers(64)))]
            for a, b, c, e in ((-w / 2 - fw, -w / 2, z0 - fw, z1 + fw), (w / 2, w / 2 + fw, z0 - fw, z1 + fw),
                               (-w / 2, w / 2, z0 - fw, z0), (-w / 2, w / 2, z1, z1 + fw)):
                parts.append(box_part(a, 0.0, c, b, 0.025, e, Mat.WOOD, fr))
            n = WALL_NORMALS[wall]
            self.add(M.concat(parts), float(np.arctan2(-n[0], n[1])), self.wall_point(wall, s))
            self.spans.append((wall, s0, s1, z0, z1))
            return

    # ------------------------------------------------------------------------------------- shell
    def shell(self, floor: tuple[Mat, np.ndarray], walls: tuple[Mat, np.ndarray], ceiling: Mat) -> None:
        W, L, H, t = self.W, self.L, self.H, 0.1
        o = self.rng.uniform(0, 3, 3)
        fmat, fcol = floor
        wmat, wcol = walls
        ccol = (0.95, 0.95, 0.94)
        self.add(M.part(*M.box(-t, -t, -t, W + t, L + t, 0.0), fmat, fcol, origin=(-o[0], -o[1], 0)), 0.0, (0, 0))
        self.add(M.part(*M.box(-t, -t, H, W + t, L + t, H + t, bottom=True), ceiling, ccol, origin=(o[1], o[2], H)),
                 0.0, (0, 0))
        for a, b in (((-t, -t, -t), (W + t, 0.0, H + t)), ((W, -t, -t), (W + t, L + t, H + t)),
                     ((-t, L, -t), (W + t, L + t, H + t)), ((-t, -t, -t), (0.0, L + t, H + t))):
            self.add(M.part(*M.box(*a, *b, bottom=True), wmat, wcol, origin=(o[2], o[0], 0.0)), 0.0, (0, 0))

    def skirting(self, door: tuple[int, float, float]) -> None:
        """Skirting boards 8 cm high along the walls, broken at the door."""
        col = pick_colour(self.rng, (WHITE, (0.5, 0.4, 0.3), (0.3, 0.3, 0.3)))
        for wall in range(4):
            length = self.wall_length(wall)
            pieces = [(0.0, length)]
            if wall == door[0]:
                pieces = [(0.0, door[1]), (door[2], length)]
            for s0, s1 in pieces:
                if s1 - s0 < 0.02:
                    continue
                box = box_part(s0 - length / 2, 0.0, 0.0, s1 - length / 2, 0.015, 0.08, Mat.PAINT, col)
                n = WALL_NORMALS[wall]
                self.add(box, float(np.arctan2(-n[0], n[1])), self.wall_point(wall, length / 2))

    def door(self) -> tuple[int, float, float]:
        """A door on a random wall: leaf, frame and handle; the floor in front of it is kept clear."""
        rng = self.rng
        wall = int(rng.integers(4))
        length = self.wall_length(wall)
        w = 0.85
        s = rng.uniform(0.25 + w / 2, length - 0.25 - w / 2)
        mat, col = furniture_surface(rng)
        fcol = pick_colour(rng, (WHITE, (0.5, 0.4, 0.3)))
        parts = [box_part(-w / 2, 0.0, 0.0, w / 2, 0.03, 2.05, mat, col),
                 box_part(-w / 2 - 0.07, 0.0, 0.0, -w / 2, 0.045, 2.12, Mat.PAINT, fcol),
                 box_part(w / 2, 0.0, 0.0, w / 2 + 0.07, 0.045, 2.12, Mat.PAINT, fcol),
                 box_part(-w / 2, 0.0, 2.05, w / 2, 0.045, 2.12, Mat.PAINT, fcol)]
        hx = (w / 2 - 0.08) * rng.choice([-1, 1])
        parts += [box_part(hx - 0.03, 0.03, 1.0, hx + 0.03, 0.045, 1.1, Mat.METAL, (0.85, 0.85, 0.85)),
                  box_part(hx - 0.06, 0.045, 1.02, hx + 0.06, 0.07, 1.04, Mat.METAL, (0.85, 0.85, 0.85))]
        n = WALL_NORMALS[wall]
        self.add(M.concat(parts), float(np.arctan2(-n[0], n[1])), self.wall_point(wall, s))
        s0, s1 = s - w / 2 - 0.07, s + w / 2 + 0.07
        self.spans.append((wall, s0, s1, 0.0, 2.12))
        a, b = self.wall_point(wall, s0), self.wall_point(wall, s1) + n * 0.9
        self.reserved.append((min(a[0], b[0]), min(a[1], b[1]), max(a[0], b[0]), max(a[1], b[1])))
        return wall, s0, s1

    def window(self, avoid: int) -> None:
        """A window on a wall other than ``avoid``: bright glass (emissive) in a frame, a sill, maybe curtains."""
        rng = self.rng
        wall = int((avoid + rng.integers(1, 4)) % 4)
        length = self.wall_length(wall)
        w = min(rng.uniform(0.8, 1.8), length - 1.0)
        z0 = rng.uniform(0.8, 1.0)
        z1 = min(z0 + rng.uniform(1.0, 1.4), self.H - 0.25)
        s = rng.uniform(0.5 + w / 2, length - 0.5 - w / 2)
        sky = np.array([1.0, 1.03, 1.1]) * rng.uniform(2.0, 3.5)
        frame = pick_colour(rng, (WHITE, (0.3, 0.3, 0.3), (0.55, 0.4, 0.25)))
        parts = [box_part(-w / 2, 0.0, z0, w / 2, 0.005, z1, Mat.WINDOW, sky)]
        f = 0.05
        for a, b, c, e in ((-w / 2 - f, -w / 2, z0 - f, z1 + f), (w / 2, w / 2 + f, z0 - f, z1 + f),
                           (-w / 2, w / 2, z0 - f, z0), (-w / 2, w / 2, z1, z1 + f),
                           (-0.02, 0.02, z0, z1), (-w / 2, w / 2, (z0 + z1) / 2 + 0.1, (z0 + z1) / 2 + 0.14)):
            parts.append(box_part(a, 0.0, c, b, 0.05, e, Mat.PAINT, frame))
        parts.append(box_part(-w / 2 - 0.1, 0.0, z0 - f - 0.03, w / 2 + 0.1, 0.18, z0 - f, Mat.PAINT, frame))
        if rng.random() < 0.6:  # curtains on both sides, floor to above the window
            cc, pr = pick_colour(rng, FABRICS + LINENS), fabric_print(rng)
            cw = rng.uniform(0.25, 0.4)
            top = min(z1 + 0.2, self.H - 0.02)
            for x0 in (-w / 2 - f - cw * 0.5, w / 2 + f - cw * 0.5):
                parts.append(box_part(x0, 0.06, 0.02, x0 + cw, 0.1, top, Mat.FABRIC, cc, pr))
            parts.append(box_part(-w / 2 - f - cw, 0.08, top, w / 2 + f + cw, 0.1, top + 0.02, Mat.METAL, (0.8, 0.8, 0.8)))
        n = WALL_NORMALS[wall]
        self.add(M.concat(parts), float(np.arctan2(-n[0], n[1])), self.wall_point(wall, s))
        self.spans.append((wall, s - w / 2 - 0.45, s + w / 2 + 0.45, z0 - 0.1, self.H))

    def fittings(self, door: tuple[int, float, float]) -> None:
        """A light switch beside the door, power sockets low on the walls: small plates where nothing stands."""
        rng = self.rng
        wall, s0, s1 = door
        length = self.wall_length(wall)
        s = s1 + 0.12 if s1 + 0.2 < length else s0 - 0.12
        spots = [(wall, s, 1.05, 0.08, 0.08)]
        for _ in range(int(rng.integers(2, 5))):
            wl = int(rng.integers(4))
            spots.append((wl, rng.uniform(0.3, self.wall_length(wl) - 0.3), 0.3, rng.choice([0.08, 0.15]), 0.08))
        for wl, sc, z, w, h in spots:
            if any(x == wl and sc - w < b1 and b0 < sc + w and ht > z - h for x, b0, b1, ht in self.tall):
                continue
            if any(x == wl and sc - w < b1 and b0 < sc + w and c0 < z + h and z - h < c1 for x, b0, b1, c0, c1 in self.spans):
                continue
            plate = box_part(-w / 2, 0.0, z - h / 2, w / 2, 0.01, z + h / 2, Mat.PLASTIC, pick_colour(rng, (WHITE, (0.8, 0.78, 0.72))))
            n = WALL_NORMALS[wl]
            self.add(plate, float(np.arctan2(-n[0], n[1])), self.wall_point(wl, sc))

    def lights(self, office: bool) -> tuple[Light, ...]:
        """One or two ceiling lights along the room's longer axis (a fixture mesh and a point light below it)."""
        rng, W, L, H = self.rng, self.W, self.L, self.H
        n = 2 if max(W, L) > 4.5 else 1
        warm = np.array([1.0, 0.93, 0.82]) if not office else np.array([0.97, 1.0, 1.03])
        power = rng.uniform(5.0, 8.0) * (H / 2.7) ** 2 / n ** 0.5
        out = []
        for k in range(n):
            f = (k + 1) / (n + 1)
            x, y = (W * f, L / 2) if W >= L else (W / 2, L * f)
            x, y = x + rng.uniform(-0.2, 0.2), y + rng.uniform(-0.2, 0.2)
            if office:
                m = box_part(x - 0.6, y - 0.3, H - 0.03, x + 0.6, y + 0.3, H, Mat.LAMP, warm * 4.0, bottom=True)
            else:
                r = rng.uniform(0.15, 0.3)
                m = cylinder_part(x, y, r, H - 0.06, H, Mat.LAMP, warm * 4.0, sides=20)
                m = M.concat([m, box_part(x - r, y - r, H - 0.061, x + r, y + r, H - 0.06, Mat.LAMP, warm * 4.0,
                                      bottom=True).select(np.arange(2))])  # the bottom face closes it
            self.add(m, 0.0, (0, 0))
            out.append(Light(np.array([x, y, H - 0.12]), warm * power))
        return tuple(out)


# ----------------------------------------------------------------------------------------- room kinds
def _bedroom(b: _Builder) -> None:
    rng = b.rng
    placed = b.against_wall(bed(rng))
    if placed is not None:
        wall, s = placed
        bw = b.tall[-1]  # the bed's span along its wall
        for sx in (-1, 1):
            if rng.random() < 0.8:
                ns = cabinet(rng, rng.uniform(0.4, 0.55), 0.4, rng.uniform(0.45, 0.6), drawers=True)
                pos = (bw[2] + 0.05 + ns.w / 2) if sx > 0 else (bw[1] - 0.05 - ns.w / 2)
                if ns.w / 2 < pos < b.wall_length(wall) - ns.w / 2:
                    b.against_wall(ns, wall, pos)
    b.against_wall(cabinet(rng, rng.uniform(0.9, 2.0), 0.6, min(rng.uniform(1.9, 2.2), b.H - 0.1)))
    if rng.random() < 0.5:
        b.against_wall(desk(rng))
    if rng.random() < 0.5:
        b.against_wall(bookshelf(rng, rng.uniform(0.6, 1.0), min(rng.uniform(1.0, 2.0), b.H - 0.2)))
    if rng.random() < 0.6:
        b.free_standing(rug(rng, rng.uniform(1.2, 2.0), rng.uniform(0.8, 1.4)), flat=True)


def _living_room(b: _Builder) -> None:
    rng = b.rng
    placed = b.against_wall(sofa(rng, int(rng.integers(2, 4))))
    if placed is not None:
        wall, s = placed
        n = WALL_NORMALS[wall]
        ct = table(rng, rng.uniform(0.8, 1.2), rng.uniform(0.5, 0.7), rng.uniform(0.38, 0.48))
        at = b.wall_point(wall, s) + n * (0.95 + 0.45 + ct.d / 2)
        if rng.random() < 0.7:
            b.free_standing(rug(rng, rng.uniform(1.6, 2.4), rng.uniform(1.2, 1.7)), wall % 2, near=at, flat=True)
        b.free_standing(ct, wall % 2, near=at, spread=0.2)
        b.against_wall(tv_stand(rng, rng.uniform(1.2, 1.8)), (wall + 2) % 4, tries=40)
    for _ in range(int(rng.integers(0, 3))):
        b.against_wall(sofa(rng, 1))
    for _ in range(int(rng.integers(1, 3))):
        b.against_wall(bookshelf(rng, rng.uniform(0.6, 1.2), min(rng.uniform(1.2, 2.1), b.H - 0.2)))
    if rng.random() < 0.5:
        b.against_wall(floor_lamp(rng))


def _kitchen(b: _Builder) -> None:
    rng = b.rng
    for _ in range(int(rng.integers(1, 3))):  # one or two runs of units, each on the first wall with room for it
        for wall in rng.permutation(4):
            run = kitchen_run(rng, min(rng.uniform(1.8, 3.6), b.wall_length(int(wall)) - 0.3), b.H)
            if b.against_wall(run, int(wall), tries=20) is not None:
                break
    t = table(rng, rng.uniform(0.7, 1.2), rng.uniform(0.6, 0.9), rng.uniform(0.72, 0.76))
    _table_with_chairs(b, t, int(rng.integers(2, 5)))
    if rng.random() < 0.5:
        b.against_wall(cabinet(rng, rng.uniform(0.6, 1.2), 0.45, rng.uniform(0.8, 1.9)))


def _office(b: _Builder) -> None:
    rng = b.rng
    for _ in range(int(rng.integers(1, 4))):
        b.against_wall(desk(rng))
    for _ in range(int(rng.integers(1, 3))):
        b.against_wall(bookshelf(rng, rng.uniform(0.7, 1.2), min(rng.uniform(1.2, 2.1), b.H - 0.2)))
    for _ in range(int(rng.integers(1, 3))):
        b.against_wall(cabinet(rng, rng.uniform(0.4, 1.0), 0.5, rng.uniform(0.7, 1.3), drawers=rng.random() < 0.5))


def _dining_room(b: _Builder) -> None:
    rng = b.rng
    t = table(rng, rng.uniform(1.2, 2.0), rng.uniform(0.8, 1.0), rng.uniform(0.72, 0.77))
    _table_with_chairs(b, t, int(rng.integers(4, 9)))
    b.against_wall(cabinet(rng, rng.uniform(1.2, 2.0), 0.45, rng.uniform(0.75, 0.95), drawers=rng.random() < 0.4))
    if rng.random() < 0.6:
        b.against_wall(bookshelf(rng, rng.uniform(0.6, 1.2), min(rng.uniform(1.2, 2.1), b.H - 0.2)))


def _table_with_chairs(b: _Builder, t: Item, n_chairs: int) -> None:
    """A table free in the room with chairs along its long sides, facing it (one footprint for the group)."""
    rng = b.rng
    per_side = max(min(int(t.w // 0.55), (n_chairs + 1) // 2), 1)
    parts = [t.mesh]
    seat = pick_colour(rng, FABRICS) if rng.random() < 0.5 else None
    proto = chair(rng, seat)
    for side in (-1, 1):
        for k in range(per_side):
            x = (k + 0.5) / per_side * t.w - t.w / 2
            y = side * (t.d / 2 + rng.uniform(0.05, 0.25))
            yaw = (np.pi if side > 0 else 0.0) + rng.normal(0, 0.12)
            parts.append(proto.mesh.transformed(M.rot_z(yaw), [x + rng.normal(0, 0.03), y, 0]))
    group = Item(M.concat(parts), t.w + 0.1, t.d + 2 * 0.55, t.height_m)
    if not b.free_standing(group):
        b.free_standing(t)


ROOM_KINDS: dict[str, tuple[float, Callable[[_Builder], None]]] = {
    "bedroom": (0.25, _bedroom), "living_room": (0.25, _living_room), "kitchen": (0.15, _kitchen),
    "office": (0.2, _office), "dining_room": (0.15, _dining_room),
}
"""Room kinds: the share of rooms of each kind, and what furnishes it."""


def build_room(seed: int, index: int) -> Room:
    """Room ``index`` of the indoor world ``seed``: a kind, a size, a shell, a door and a window, furniture,
    pictures and ceiling lights."""
    rng = room_rng(seed, index)
    names = list(ROOM_KINDS)
    kind = names[int(rng.choice(len(names), p=[ROOM_KINDS[k][0] for k in names]))]
    W = rng.uniform(3.0, MAX_ROOM_M[0])
    L = rng.uniform(3.5, MAX_ROOM_M[1])
    H = rng.uniform(2.4, MAX_ROOM_M[2])
    b = _Builder(rng, kind, (W, L, H))
    if kind in ("bedroom", "living_room") and rng.random() < 0.6:
        floor = (Mat.CARPET, pick_colour(rng, FABRICS + LINENS, 0.1))
    elif kind == "kitchen" or (kind == "office" and rng.random() < 0.5):
        floor = (Mat.FLOOR_TILES, pick_colour(rng, ((0.9, 0.9, 0.88), (0.7, 0.65, 0.6), (0.45, 0.45, 0.47), (0.8, 0.75, 0.65))))
    elif kind == "office":
        floor = (Mat.CARPET, pick_colour(rng, ((0.35, 0.35, 0.38), (0.3, 0.33, 0.4), (0.45, 0.4, 0.35))))
    else:
        floor = (Mat.PLANKS, pick_colour(rng, WOODS))
    walls = (Mat.WALLPAPER if rng.random() < 0.25 and kind != "office" else Mat.PAINT, pick_colour(rng, WALL_PAINTS, 0.03))
    b.shell(floor, walls, Mat.CEILING_PANELS if kind == "office" else Mat.CEILING)
    door = b.door()
    b.skirting(door)
    b.window(door[0])
    ROOM_KINDS[kind][1](b)
    if rng.random() < 0.6:
        b.against_wall(plant(rng))
    for wall in range(4):
        for _ in range(int(rng.integers(0, 3))):
            b.picture(wall)
    b.fittings(door)
    lights = b.lights(kind == "office")
    ambient = np.array([0.32, 0.3, 0.28]) * rng.uniform(0.8, 1.2)
    return Room(kind, (float(W), float(L), float(H)), M.concat(b.parts), lights, ambient,
                np.array(b.footprints, float).reshape(-1, 4))


def empty_room(size_m: tuple[float, float, float], light_m=None, wall: Mat = Mat.PAINT) -> Room:
    """A hand-made room: the shell of ``size_m`` (W, L, H) only (no door, window or furniture), one light
    (default: 0.12 m below the middle of the ceiling). For tests with known distances."""
    W, L, H = size_m
    b = _Builder(np.random.default_rng(0), "empty", (W, L, H))
    b.shell((Mat.PLANKS, np.ones(3)), (wall, np.array(WALL_PAINTS[0])), Mat.CEILING)
    pos = np.array([W / 2, L / 2, H - 0.12]) if light_m is None else np.asarray(light_m, float)
    return Room("empty", (float(W), float(L), float(H)), M.concat(b.parts), (Light(pos, np.full(3, 6.0)),),
                np.full(3, 0.3))


def scene_name(room: Room, index: int) -> str:
    """The room's folder name in Ma's layout: ``<kind>_<index + 1, 4 digits>`` (``bedroom_0007``)."""
    return f"{room.kind}_{index + 1:04d}"
