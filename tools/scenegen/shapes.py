"""Church furniture as meshes in local frames (origin at the base centre, front towards -y)."""

from __future__ import annotations

import numpy as np

from .mesh import Mesh, box, grid_surface, lathe, merge, relief_panel, rotation_x, segments

FINE_M = 0.03  # vertex spacing on lit detail (statues, frames, pulpit), m
MEDIUM_M = 0.05  # organ pipes, furniture, m
COARSE_M = 0.25  # vault, dome, piers away from the cameras, m


def compact(mesh: Mesh, keep_faces: np.ndarray) -> Mesh:
    """Only the kept faces and the vertices they use."""
    faces = mesh.faces[keep_faces]
    used, inverse = np.unique(faces, return_inverse=True)
    return Mesh(mesh.vertices[used], inverse.reshape(faces.shape))


def torus(major_m: float, minor_m: float, spacing_m: float) -> Mesh:
    """A torus about +z through the origin."""

    def point(u, v):
        theta, phi = 2 * np.pi * u, 2 * np.pi * v
        r = major_m + minor_m * np.cos(phi)
        return np.stack([r * np.cos(theta), r * np.sin(theta), minor_m * np.sin(phi)], axis=-1)

    return grid_surface(
        point,
        segments(2 * np.pi * major_m, spacing_m, 12),
        segments(2 * np.pi * minor_m, spacing_m, 8),
    )


def tube_between(a, b, radius_m: float, spacing_m: float) -> Mesh:
    """A closed rounded rod (capsule-like lathe) from point a to point b."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    length = float(np.linalg.norm(b - a))
    caps = np.linspace(0.0, np.pi / 2, 5)
    z = np.concatenate([-radius_m * np.cos(caps), length + radius_m * np.sin(caps)])
    r = np.concatenate([radius_m * np.sin(caps), radius_m * np.cos(caps)])
    rod = lathe(z, r, spacing_m)
    axis = (b - a) / length
    # Rotation taking +z to ``axis`` (Rodrigues).
    k = np.cross([0.0, 0.0, 1.0], axis)
    s, c = np.linalg.norm(k), float(axis[2])
    if s < 1e-12:
        rot = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        k = k / s
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        rot = np.eye(3) + s * K + (1 - c) * K @ K
    return rod.transformed(rot, a)


def robed_figure(height_m: float, spacing_m: float, blessing: bool, seed: int) -> Mesh:
    """A standing robed figure: drapery folds, head, arms (one raised if ``blessing``)."""
    rng = np.random.default_rng(seed)
    h = height_m
    z = h * np.array([0.0, 0.02, 0.2, 0.45, 0.55, 0.7, 0.8, 0.84, 0.865, 0.88])
    r = h * np.array([0.0, 0.17, 0.155, 0.13, 0.12, 0.135, 0.13, 0.085, 0.04, 0.035])
    phases = rng.uniform(0, 2 * np.pi, 3)

    def folds(theta, zz):
        # Vertical drapery folds, deeper towards the hem: 1-3 cm relief casting raking shadows.
        depth = 0.012 + 0.02 * np.clip(1 - zz / (0.75 * h), 0, 1)
        wave = np.sin(9 * theta + phases[0] + 2.0 * zz) + 0.5 * np.sin(17 * theta + phases[1])
        fade = np.clip((0.8 * h - zz) / 0.08, 0.0, 1.0)  # folds die out below the shoulders
        return depth * wave * fade

    body = lathe(z, r, spacing_m, relief=folds)
    head_r = 0.065 * h
    head = lathe(
        head_r * np.cos(np.linspace(np.pi, 0, 9)) + 0.93 * h,
        head_r * np.sin(np.linspace(np.pi, 0, 9)),
        spacing_m,
    )
    shoulder_l, shoulder_r = np.array([-0.13, 0, 0.78]) * h, np.array([0.13, 0, 0.78]) * h
    arm_r = 0.035 * h
    parts = [body, head]
    parts.append(tube_between(shoulder_l, np.array([-0.16, -0.12, 0.55]) * h, arm_r, spacing_m))
    parts.append(
        tube_between(
            np.array([-0.16, -0.12, 0.55]) * h,
            np.array([-0.05, -0.2, 0.6]) * h,
            arm_r * 0.9,
            spacing_m,
        )
    )
    if blessing:
        elbow = np.array([0.2, -0.1, 0.72]) * h
        parts.append(tube_between(shoulder_r, elbow, arm_r, spacing_m))
        parts.append(tube_between(elbow, np.array([0.22, -0.16, 0.95]) * h, arm_r * 0.9, spacing_m))
        halo = torus(0.11 * h, 0.008 * h, spacing_m).transformed(
            rotation_x(np.pi / 2), [0, 0.06 * h, 0.94 * h]
        )
        parts.append(halo)
    else:
        parts.append(tube_between(shoulder_r, np.array([0.17, -0.1, 0.55]) * h, arm_r, spacing_m))
        parts.append(
            tube_between(
                np.array([0.17, -0.1, 0.55]) * h,
                np.array([0.06, -0.19, 0.62]) * h,
                arm_r * 0.9,
                spacing_m,
            )
        )
    return merge(parts)


def column(height_m: float, radius_m: float, spacing_m: float, flutes: int = 16) -> Mesh:
    """A fluted column with base and capital mouldings."""
    h, r = height_m, radius_m
    z = np.array([0.0, 0.0, 0.12, 0.16, 0.22, 0.26, h - 0.3, h - 0.25, h - 0.12, h - 0.1, h, h])
    rr = r * np.array([0.0, 1.45, 1.45, 1.25, 1.2, 1.0, 0.92, 1.1, 1.3, 1.45, 1.45, 0.0])

    def flute(theta, zz):
        shaft = (zz > 0.3) & (zz < h - 0.32)
        return -0.15 * r * np.abs(np.sin(flutes * theta / 2)) * shaft

    return lathe(z, rr, spacing_m, relief=flute)


def pier(height_m: float, half_width_m: float, spacing_m: float) -> Mesh:
    """A square baroque pier with plinth and capital (half-width at the shaft)."""
    h, w = height_m, half_width_m
    z = np.array([0.0, 0.0, 0.5, 0.6, 0.7, h - 1.2, h - 1.0, h - 0.6, h - 0.4, h, h])
    r = w * np.array([0.0, 1.35, 1.35, 1.2, 1.0, 1.0, 1.15, 1.15, 1.4, 1.4, 0.0])
    return lathe(z, r, spacing_m, square=0.92)


def pulpit(spacing_m: float) -> Mesh:
    """Tub on a corbel, panelled with carved reliefs, and a sounding board above (1.9 m up)."""
    z = np.array([0.0, 0.15, 0.5, 0.75, 0.8, 1.5, 1.55, 1.6, 1.6])
    r = np.array([0.0, 0.12, 0.45, 0.65, 0.7, 0.7, 0.76, 0.76, 0.0])

    def panels(theta, zz):
        band = (zz > 0.85) & (zz < 1.45)
        return 0.03 * (np.cos(8 * theta) > 0.6) * band + 0.01 * np.sin(24 * theta) * band

    tub = lathe(z, r, spacing_m, relief=panels)
    board_z = np.array([2.9, 2.9, 3.0, 3.05, 3.3, 3.7, 3.75])
    board_r = np.array([0.0, 1.0, 1.02, 0.95, 0.6, 0.1, 0.0])

    def scallops(theta, zz):
        return 0.04 * np.abs(np.sin(6 * theta)) * (zz < 3.06)

    board = lathe(board_z, board_r, spacing_m, relief=scallops)
    return merge([tub, board])


def painting_canvas(width_m: float, height_m: float, spacing_m: float, seed: int) -> Mesh:
    """The canvas of an altar painting, facing -y, with 1-2 mm impasto relief."""
    rng = np.random.default_rng(seed)
    kx, kz, phase = rng.uniform(8, 20, 3), rng.uniform(8, 20, 3), rng.uniform(0, 6, 3)

    def depth(x, z):
        return 0.0015 * sum(np.sin(kx[i] * x + phase[i]) * np.sin(kz[i] * z) for i in range(3)) / 3

    return relief_panel(width_m, height_m, spacing_m, depth, texcoords=True)


def painting_image(width_px: int, height_px: int, seed: int) -> np.ndarray:
    """A procedural baroque altarpiece (uint8 RGB, row 0 at the top): a glory of light and
    clouds, a haloed central figure in red and blue robes, a dark crowd along the bottom."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:height_px, 0:width_px]
    u, v = x / (width_px - 1), 1.0 - y / (height_px - 1)  # v up
    sky = np.stack([0.25 + 0.5 * v, 0.18 + 0.35 * v, 0.12 + 0.1 * v], axis=-1)
    cx, cy = 0.5, 0.7
    angle, radius = np.arctan2(v - cy, u - cx), np.hypot(u - cx, (v - cy) * height_px / width_px)
    rays = 0.5 + 0.5 * np.cos(24 * angle)
    glory = np.exp(-radius / 0.25) * (0.6 + 0.4 * rays)
    image = sky + glory[..., None] * np.array([0.9, 0.75, 0.4])
    for _ in range(40):  # clouds
        bx, by = rng.uniform(0, 1), rng.uniform(0.35, 1.0)
        r = rng.uniform(0.04, 0.12)
        blob = np.exp(-(((u - bx) ** 2 + ((v - by) * height_px / width_px) ** 2) / r**2))
        image = image * (1 - 0.5 * blob[..., None]) + 0.5 * blob[..., None] * np.array(
            [0.85, 0.8, 0.75]
        )

    def ellipse(ex, ey, rx, ry):
        return ((u - ex) / rx) ** 2 + ((v - ey) / ry) ** 2 < 1.0

    robe = ellipse(0.5, 0.5, 0.14, 0.2)
    image[robe] = np.array([0.6, 0.12, 0.1])
    image[ellipse(0.5, 0.47, 0.08, 0.17) & robe] = np.array([0.12, 0.2, 0.55])
    head = ellipse(0.5, 0.745, 0.045, 0.032)
    halo = ellipse(0.5, 0.75, 0.08, 0.056) & ~ellipse(0.5, 0.75, 0.07, 0.049)
    image[halo] = np.array([0.95, 0.8, 0.35])
    image[head] = np.array([0.85, 0.65, 0.5])
    for k in range(9):  # the crowd below
        fx = (k + 0.5) / 9 + rng.uniform(-0.03, 0.03)
        tone = rng.uniform(0.1, 0.35, 3)
        image[ellipse(fx, 0.12, 0.05, 0.13)] = tone
        image[ellipse(fx, 0.27, 0.025, 0.018)] = np.array([0.6, 0.45, 0.35])
    image = image * (0.92 + 0.08 * rng.random(image.shape[:2]))[..., None]  # brushwork
    return (np.clip(image, 0.0, 1.0) * 255).astype(np.uint8)


def carved_frame(inner_w: float, inner_h: float, band_m: float, spacing_m: float) -> Mesh:
    """A carved gilt frame around an opening, facing -y: moulding + bead-and-leaf ornament."""
    outer_w, outer_h = inner_w + 2 * band_m, inner_h + 2 * band_m

    def depth(x, z):
        into = np.minimum(outer_w / 2 - np.abs(x), outer_h / 2 - np.abs(z))  # from the outer edge
        t = np.clip(into / band_m, 0.0, 1.0)
        along = np.where(outer_w / 2 - np.abs(x) < outer_h / 2 - np.abs(z), z, x)
        moulding = 0.06 * np.sin(np.pi * t) ** 0.6 + 0.03 * t + 0.015 * np.cos(5 * np.pi * t)
        ornament = (
            0.025 * np.clip(np.sin(2 * np.pi * along / 0.22), 0, None) * np.sin(np.pi * t) ** 4
        )
        return moulding + ornament + 0.015 * (1 - np.cos(np.pi * t))

    full = relief_panel(outer_w, outer_h, spacing_m, depth)
    centroid = full.vertices[full.faces].mean(axis=1)
    opening = (np.abs(centroid[:, 0]) < inner_w / 2) & (np.abs(centroid[:, 2]) < inner_h / 2)
    return compact(full, ~opening)


def organ(width_m: float, spacing_m: float, seed: int) -> tuple[Mesh, Mesh]:
    """Organ loft: (serpentine balustraded parapet with the loft floor, row of pipes + case).

    Local frame: wall at y = 0, the loft projecting towards -y by 2.5 m, floor top at z = 0.
    """
    rng = np.random.default_rng(seed)
    half = width_m / 2
    depth_m, parapet_m = 2.5, 1.1

    def parapet_front(u, v):
        x = (u - 0.5) * width_m
        y = -depth_m + 0.35 * (1 - np.cos(np.pi * x / half)) / 2
        z = v * parapet_m - 0.35
        balusters = 0.03 * np.abs(np.sin(np.pi * x / 0.16)) * ((z > 0.15) & (z < 0.9))
        rail = 0.05 * (z > 0.92)
        return np.stack([x, y - balusters - rail, z], axis=-1)

    parapet = grid_surface(
        parapet_front, segments(width_m, spacing_m), segments(parapet_m, spacing_m)
    )
    floor = box([half, depth_m / 2 - 0.1, 0.18], 0.1).transformed(
        None, [0, -depth_m / 2 + 0.1, -0.18]
    )
    loft = merge([parapet, floor])
    pipes = []
    n_pipes = 19
    xs = np.linspace(-half + 0.6, half - 0.6, n_pipes)
    for i, x in enumerate(xs):
        tower = 1.0 + 0.8 * np.cos(np.pi * x / half * 1.5) ** 2
        length = 2.2 + 1.8 * tower / 1.8 + rng.uniform(-0.1, 0.1)
        radius = 0.06 + 0.03 * tower / 1.8
        foot = 0.4
        pz = np.array([0.0, 0.0, foot, foot + 0.05, foot + length, foot + length])
        pr = np.array([0.0, 0.015, radius, radius, radius, 0.0])

        def mouth(theta, zz, foot=foot, radius=radius):
            # The pipe mouth: a flattened lip just above the foot.
            return (
                -0.4
                * radius
                * ((zz > foot + 0.1) & (zz < foot + 0.25))
                * (np.cos(theta + np.pi / 2) > 0.7)
            )

        pipe = lathe(pz, pr, spacing_m, relief=mouth)
        pipes.append(pipe.transformed(None, [x, -0.7 - 0.15 * (i % 2), 0.1]))
    case_top = box([half - 0.2, 0.35, 0.2], 0.1).transformed(None, [0, -0.4, 5.2])
    case_base = box([half - 0.2, 0.5, 0.25], 0.1).transformed(None, [0, -0.55, 0.25])
    return loft, merge([*pipes, case_top, case_base])


def chandelier(spacing_m: float, arms: int = 12) -> Mesh:
    """Baroque chandelier, origin at the bottom finial: a turned stem, arms, candles and crown."""
    z = np.array([0.0, 0.0, 0.15, 0.3, 0.5, 0.75, 0.9, 1.1, 1.3, 1.5, 1.6, 1.6])
    r = np.array([0.0, 0.04, 0.1, 0.25, 0.32, 0.2, 0.12, 0.2, 0.1, 0.06, 0.05, 0.0])
    parts = [lathe(z, r, spacing_m)]
    for k in range(arms):
        a = 2 * np.pi * k / arms
        d = np.array([np.cos(a), np.sin(a), 0.0])
        tip = 1.1 * d + [0, 0, 0.7]
        parts.append(tube_between([0, 0, 0.5], 0.6 * d + [0, 0, 0.45], 0.03, spacing_m))
        parts.append(tube_between(0.6 * d + [0, 0, 0.45], tip, 0.03, spacing_m))
        cup = lathe(np.array([0.0, 0.05, 0.08, 0.08]), np.array([0.0, 0.07, 0.07, 0.0]), spacing_m)
        candle = lathe(
            np.array([0.0, 0.0, 0.22, 0.22]), np.array([0.0, 0.025, 0.025, 0.0]), spacing_m
        )
        parts.append(cup.transformed(None, tip))
        parts.append(candle.transformed(None, tip + np.array([0, 0, 0.08])))
    parts.append(torus(0.6, 0.035, spacing_m).transformed(None, [0, 0, 0.45]))
    parts.append(torus(0.3, 0.03, spacing_m).transformed(None, [0, 0, 1.3]))
    return merge(parts)


def pew_block(length_m: float, rows: int, row_pitch_m: float, spacing_m: float) -> Mesh:
    """Rows of pews along +y (pew length along y), first row at x = 0, rows towards +x."""
    parts = []
    for i in range(rows):
        x = i * row_pitch_m
        parts.append(box([0.2, length_m / 2, 0.03], spacing_m).transformed(None, [x, 0, 0.45]))
        parts.append(
            box([0.03, length_m / 2, 0.25], spacing_m).transformed(None, [x + 0.22, 0, 0.8])
        )
        parts.append(
            box([0.03, length_m / 2, 0.15], spacing_m).transformed(None, [x - 0.3, 0, 0.9])
        )
        for end in (-1, 1):
            parts.append(
                box([0.3, 0.03, 0.55], spacing_m).transformed(None, [x, end * length_m / 2, 0.55])
            )
    return merge(parts)


def confessional(spacing_m: float) -> Mesh:
    """A three-bay confessional 2.4 x 1.2 x 2.8 m, front towards -y, origin at the floor centre."""
    parts = [box([1.2, 0.6, 1.2], spacing_m).transformed(None, [0, 0, 1.2])]
    for x in (-0.8, 0.0, 0.8):
        parts.append(box([0.33, 0.05, 0.9], spacing_m).transformed(None, [x, -0.63, 1.1]))
    parts.append(box([1.3, 0.65, 0.12], spacing_m).transformed(None, [0, 0, 2.5]))
    crest = lathe(
        np.array([0.0, 0.0, 0.2, 0.28, 0.28]), np.array([0.0, 0.45, 0.3, 0.1, 0.0]), spacing_m
    )
    parts.append(crest.transformed(None, [0, 0, 2.62]))
    return merge(parts)


def octagonal_font(radius_m: float, height_m: float) -> Mesh:
    """Convex octagonal baptismal font (also its own collision hull)."""
    angles = np.arange(8) * np.pi / 4 + np.pi / 8
    ring = np.column_stack([np.cos(angles), np.sin(angles), np.zeros(8)]) * radius_m
    top = ring * [1, 1, 0] + [0, 0, height_m]
    vertices = np.concatenate([ring * 0.75, top, [[0, 0, 0], [0, 0, height_m]]])
    faces = []
    for i in range(8):
        j = (i + 1) % 8
        faces += [[i, j, 8 + j], [i, 8 + j, 8 + i], [16, j, i], [17, 8 + i, 8 + j]]
    return Mesh(vertices, np.array(faces))


def barrel_vault_with_dome(
    length_m: float,
    half_span_m: float,
    spring_m: float,
    rise_m: float,
    dome_r_m: float,
    drum_top_m: float,
    dome_rise_m: float,
    spacing_m: float,
) -> Mesh:
    """Barrel vault along x (normals down, into the church) cut open for a drum and dome."""

    def vault(u, v):
        x = (u - 0.5) * length_m
        phi = np.pi * v
        return np.stack([x, half_span_m * np.cos(phi), spring_m + rise_m * np.sin(phi)], axis=-1)

    arc = np.pi * max(half_span_m, rise_m)  # bounds the step at the steepest part
    barrel = grid_surface(vault, segments(length_m, spacing_m), segments(arc, spacing_m))
    centroid = barrel.vertices[barrel.faces].mean(axis=1)
    barrel = compact(barrel, np.hypot(centroid[:, 0], centroid[:, 1]) > dome_r_m)
    if dome_r_m <= 0:
        return barrel

    def vault_height(y):
        return spring_m + rise_m * np.sqrt(np.clip(1 - (y / half_span_m) ** 2, 0, 1))

    def drum(u, v):
        theta = 2 * np.pi * u
        x, y = dome_r_m * np.cos(theta), dome_r_m * np.sin(theta)
        z = vault_height(y) + v * (drum_top_m - vault_height(y))
        return np.stack([x, y, z], axis=-1)

    def dome(u, v):
        theta, psi = 2 * np.pi * u, 0.5 * np.pi * v
        r = dome_r_m * np.cos(psi)
        return np.stack(
            [r * np.cos(theta), r * np.sin(theta), drum_top_m + dome_rise_m * np.sin(psi)], axis=-1
        )

    n_around = segments(2 * np.pi * dome_r_m, spacing_m)
    drum_mesh = grid_surface(drum, n_around, segments(drum_top_m - spring_m, spacing_m), flip=True)
    dome_arc = np.pi / 2 * max(dome_r_m, dome_rise_m)
    dome_mesh = grid_surface(dome, n_around, segments(dome_arc, spacing_m), flip=True)
    return merge([barrel, drum_mesh, dome_mesh])
