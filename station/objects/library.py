"""A procedural library of the GPNet paper's object categories.

Each category draws graspable dimensions (at least one extent fits an 85 mm gripper) from a
``numpy.random.Generator``, so the same seed gives the same object. Concave shapes (mug, bowl)
are built from convex pieces by construction (wall sectors, handle segments), an exact convex
decomposition. Object frame O: origin at the bottom centre, z up, resting upright on z = 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from station.errors import ObjectSpecError
from station.objects.geometry import ObjectGeometry, Piece, mass_properties_of_pieces, pose_matrix

PALETTE = [
    (0.80, 0.15, 0.15, 1.0),
    (0.15, 0.45, 0.80, 1.0),
    (0.95, 0.75, 0.10, 1.0),
    (0.20, 0.65, 0.30, 1.0),
    (0.55, 0.25, 0.70, 1.0),
    (0.95, 0.50, 0.15, 1.0),
    (0.10, 0.70, 0.70, 1.0),
    (0.85, 0.85, 0.85, 1.0),
    (0.35, 0.22, 0.12, 1.0),
    (0.90, 0.40, 0.60, 1.0),
]


def _color(rng: np.random.Generator) -> tuple[float, float, float, float]:
    return PALETTE[int(rng.integers(len(PALETTE)))]


def _at(x: float = 0.0, y: float = 0.0, z: float = 0.0, rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    return pose_matrix(rpy, (x, y, z))


def _ring_sector(
    r_in0: float,
    r_out0: float,
    r_in1: float,
    r_out1: float,
    z0: float,
    z1: float,
    a0: float,
    a1: float,
) -> np.ndarray:
    """Vertices of a convex sector of a (possibly conical) shell between z0 and z1."""
    verts = []
    for z, ri, ro in ((z0, r_in0, r_out0), (z1, r_in1, r_out1)):
        for a in (a0, a1):
            c, s = math.cos(a), math.sin(a)
            verts.append((ri * c, ri * s, z))
            verts.append((ro * c, ro * s, z))
        # A mid-angle outer vertex on the circle keeps the outer face round-ish.
        am = 0.5 * (a0 + a1)
        verts.append((ro * math.cos(am), ro * math.sin(am), z))
    return np.array(verts)


def _finish(
    name: str, category: str, pieces: list[Piece], density: float, dims: dict, friction: float = 0.6
) -> ObjectGeometry:
    mass, com, inertia = mass_properties_of_pieces(pieces, density)
    return ObjectGeometry(
        name=name,
        category=category,
        pieces=pieces,
        mass=mass,
        com=com,
        inertia=inertia,
        friction=friction,
        dimensions=dims,
    )


def make_cuboid(name: str, rng: np.random.Generator) -> ObjectGeometry:
    """A wooden block: sides 30-90 mm, at least one side under 70 mm."""
    size = rng.uniform(0.03, 0.09, 3)
    size[int(rng.integers(3))] = rng.uniform(0.03, 0.07)
    pieces = [Piece("box", tuple(size), _at(z=size[2] / 2), rgba=_color(rng))]
    return _finish(
        name, "cuboid", pieces, rng.uniform(400, 700), {"x": size[0], "y": size[1], "z": size[2]}
    )


def make_cylinder(name: str, rng: np.random.Generator) -> ObjectGeometry:
    """A solid cylinder: radius 20-38 mm, height 50-150 mm."""
    r, h = rng.uniform(0.02, 0.038), rng.uniform(0.05, 0.15)
    pieces = [Piece("cylinder", (r, h), _at(z=h / 2), rgba=_color(rng))]
    return _finish(name, "cylinder", pieces, rng.uniform(300, 700), {"radius": r, "height": h})


def make_soda_can(name: str, rng: np.random.Generator) -> ObjectGeometry:
    """A 330 ml-class can: radius 31-34 mm, height 110-125 mm, with a silver lid."""
    r, h = rng.uniform(0.031, 0.034), rng.uniform(0.110, 0.125)
    lid = 0.004
    pieces = [
        Piece("cylinder", (r, h - lid), _at(z=(h - lid) / 2), rgba=_color(rng)),
        Piece("cylinder", (r * 0.9, lid), _at(z=h - lid / 2), rgba=(0.8, 0.8, 0.82, 1.0)),
    ]
    return _finish(name, "soda_can", pieces, rng.uniform(250, 450), {"radius": r, "height": h})


def make_bottle(name: str, rng: np.random.Generator) -> ObjectGeometry:
    """A bottle: body radius 28-38 mm, body 100-160 mm, a conical shoulder, neck and cap."""
    rb, hb = rng.uniform(0.028, 0.038), rng.uniform(0.10, 0.16)
    hs = rng.uniform(0.025, 0.04)
    rn, hn = rng.uniform(0.012, 0.016), rng.uniform(0.025, 0.045)
    color = _color(rng)
    n = 16
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = lambda r, z: np.c_[r * np.cos(ang), r * np.sin(ang), np.full(n, z)]  # noqa: E731
    shoulder = np.vstack([ring(rb, hb), ring(rn, hb + hs)])
    pieces = [
        Piece("cylinder", (rb, hb), _at(z=hb / 2), rgba=color),
        Piece("convex", vertices=shoulder, rgba=color),
        Piece("cylinder", (rn, hn), _at(z=hb + hs + hn / 2), rgba=color),
        Piece(
            "cylinder", (rn * 1.15, 0.012), _at(z=hb + hs + hn + 0.006), rgba=(0.9, 0.9, 0.9, 1.0)
        ),
    ]
    dims = {"body_radius": rb, "body_height": hb, "neck_radius": rn, "height": hb + hs + hn + 0.012}
    # Thin-walled bottles filled with water: an effective density well below water's.
    return _finish(name, "bottle", pieces, rng.uniform(300, 600), dims)


def make_mug(name: str, rng: np.random.Generator, sectors: int = 10) -> ObjectGeometry:
    """A mug: outer radius 34-40 mm, height 80-105 mm, 6 mm wall, a C-shaped handle."""
    ro, h = rng.uniform(0.034, 0.040), rng.uniform(0.08, 0.105)
    t, tb = 0.006, 0.008
    ri = ro - t
    color = _color(rng)
    pieces = [Piece("cylinder", (ro, tb), _at(z=tb / 2), rgba=color)]
    for k in range(sectors):
        a0, a1 = 2 * np.pi * k / sectors, 2 * np.pi * (k + 1) / sectors
        v = _ring_sector(ri, ro, ri, ro, tb, h, a0, a1)
        pieces.append(Piece("convex", vertices=v, rgba=color))
    # Handle on +x: two horizontal arms and a vertical grip.
    hw, hd = 0.012, 0.010  # handle bar width (y) and thickness
    reach = rng.uniform(0.025, 0.032)
    z_lo, z_hi = 0.25 * h, 0.8 * h
    x_out = ro + reach
    pieces += [
        Piece("box", (reach + t, hw, hd), _at(x=ro - t / 2 + reach / 2, z=z_hi), rgba=color),
        Piece("box", (reach + t, hw, hd), _at(x=ro - t / 2 + reach / 2, z=z_lo), rgba=color),
        Piece("box", (hd, hw, z_hi - z_lo + hd), _at(x=x_out, z=0.5 * (z_lo + z_hi)), rgba=color),
    ]
    dims = {"radius": ro, "height": h, "wall": t, "handle_reach": reach}
    return _finish(name, "mug", pieces, rng.uniform(1300, 1700), dims)


def make_bowl(name: str, rng: np.random.Generator, sectors: int = 12) -> ObjectGeometry:
    """A bowl: rim radius 55-75 mm, height 40-60 mm, 5 mm conical wall, a foot disk."""
    R, h = rng.uniform(0.055, 0.075), rng.uniform(0.04, 0.06)
    t = 0.005
    rb = rng.uniform(0.45, 0.6) * R
    color = _color(rng)
    pieces = [Piece("cylinder", (rb + t, t), _at(z=t / 2), rgba=color)]
    for k in range(sectors):
        a0, a1 = 2 * np.pi * k / sectors, 2 * np.pi * (k + 1) / sectors
        v = _ring_sector(rb, rb + t, R - t, R, t, h, a0, a1)
        pieces.append(Piece("convex", vertices=v, rgba=color))
    dims = {"rim_radius": R, "height": h, "foot_radius": rb}
    return _finish(name, "bowl", pieces, rng.uniform(1800, 2400), dims)


def make_tissue_box(name: str, rng: np.random.Generator) -> ObjectGeometry:
    """A pocket tissue box: 120-180 x 55-75 x 50-80 mm, with a tissue tuft on top."""
    lx, ly, lz = rng.uniform(0.12, 0.18), rng.uniform(0.055, 0.075), rng.uniform(0.05, 0.08)
    pieces = [
        Piece("box", (lx, ly, lz), _at(z=lz / 2), rgba=_color(rng)),
        Piece(
            "box",
            (0.4 * lx, 0.3 * ly, 0.012),
            _at(z=lz + 0.006),
            rgba=(0.97, 0.97, 0.97, 1.0),
            collision=False,
        ),
    ]
    return _finish(name, "tissue_box", pieces, rng.uniform(120, 250), {"x": lx, "y": ly, "z": lz})


def make_toy_car(name: str, rng: np.random.Generator) -> ObjectGeometry:
    """A toy car: body 80-120 x 40-55 mm, a cabin, four wheels."""
    lx, ly, lz = rng.uniform(0.08, 0.12), rng.uniform(0.04, 0.055), rng.uniform(0.022, 0.032)
    rw, tw = rng.uniform(0.011, 0.015), 0.01
    color = _color(rng)
    z_body = rw + lz / 2
    pieces = [
        Piece("box", (lx, ly, lz), _at(z=z_body), rgba=color),
        Piece(
            "box",
            (0.5 * lx, 0.85 * ly, 0.7 * lz),
            _at(x=-0.05 * lx, z=rw + lz + 0.35 * lz),
            rgba=(0.6, 0.8, 0.95, 1.0),
        ),
    ]
    for sx in (-1, 1):
        for sy in (-1, 1):
            pieces.append(
                Piece(
                    "cylinder",
                    (rw, tw),
                    _at(
                        x=sx * 0.32 * lx,
                        y=sy * (ly / 2 - tw / 2 + 0.002),
                        z=rw,
                        rpy=(np.pi / 2, 0, 0),
                    ),
                    rgba=(0.1, 0.1, 0.1, 1.0),
                )
            )
    dims = {"x": lx, "y": ly, "z": rw + 1.7 * lz}
    return _finish(name, "toy_car", pieces, rng.uniform(600, 1000), dims)


CATEGORIES: dict[str, Callable[[str, np.random.Generator], ObjectGeometry]] = {
    "bowl": make_bowl,
    "bottle": make_bottle,
    "mug": make_mug,
    "cylinder": make_cylinder,
    "cuboid": make_cuboid,
    "tissue_box": make_tissue_box,
    "soda_can": make_soda_can,
    "toy_car": make_toy_car,
}


def make_object(category: str, name: str, rng: np.random.Generator) -> ObjectGeometry:
    """A random object of ``category`` (one of :data:`CATEGORIES`) named ``name``."""
    try:
        factory = CATEGORIES[category]
    except KeyError:
        raise ObjectSpecError(
            f"unknown object category {category!r}; valid: {', '.join(sorted(CATEGORIES))}"
        ) from None
    return factory(name, rng)
