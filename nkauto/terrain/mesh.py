"""The triangulated, textured mesh of a DEM (the seed's TMM and texture map, §4.2, Fig. 10).

One vertex per seen cell (unseen cells leave holes); each 2x2 block of cells gives two triangles
when all four are seen, one when three are. Blocks whose height range exceeds ``max_step_m``
(a depth edge, typically the border of an occlusion) are left open. The texture is the DEM's
per-cell grey level (:func:`nkauto.ground.dem_build.orthophoto`): vertex colours in PLY (binary),
a PNG texture map with ``vt`` coordinates in OBJ (+ MTL). Files are written atomically.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from nkauto.errors import UserError
from nkauto.files import atomic_file


def dem_mesh(heights: np.ndarray, origin, resolution_m: float, max_step_m: float | None = None
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices (n, 3) world metres, faces (m, 3) int32 counter-clockwise seen from above,
    cell (j, i) of each vertex (n, 2))."""
    h = np.asarray(heights, float)
    ny, nx = h.shape
    seen = np.isfinite(h)
    index = np.full(h.shape, -1, np.int64)
    jj, ii = np.nonzero(seen)
    index[jj, ii] = np.arange(len(jj))
    verts = np.column_stack([origin[0] + ii * resolution_m, origin[1] + jj * resolution_m, h[jj, ii]])
    a, b = index[:-1, :-1], index[:-1, 1:]  # (j, i), (j, i+1)
    c, d = index[1:, :-1], index[1:, 1:]    # (j+1, i), (j+1, i+1)
    if max_step_m is not None:
        blk = np.stack([h[:-1, :-1], h[:-1, 1:], h[1:, :-1], h[1:, 1:]])
        filled = np.where(np.isfinite(blk), blk, np.nan)
        hi = np.where(np.isfinite(blk), blk, -np.inf).max(axis=0)
        lo = np.where(np.isfinite(filled), filled, np.inf).min(axis=0)
        with np.errstate(invalid="ignore"):
            steep = (hi - lo) > max_step_m  # all-unseen blocks: -inf - inf, not steep (and not meshed)
    else:
        steep = np.zeros(a.shape, bool)
    faces = []
    n_seen = (a >= 0).astype(int) + (b >= 0) + (c >= 0) + (d >= 0)
    full = (n_seen == 4) & ~steep
    for tri in ((a, b, d), (a, d, c)):  # both triangles of a full block
        faces.append(np.stack([t[full] for t in tri], axis=1))
    # blocks with exactly three seen corners: the one triangle they hold
    three = (n_seen == 3) & ~steep
    for missing, tri in (((a < 0), (b, d, c)), ((b < 0), (a, d, c)), ((c < 0), (a, b, d)), ((d < 0), (a, b, c))):
        m = three & missing
        faces.append(np.stack([t[m] for t in tri], axis=1))
    F = np.concatenate(faces).astype(np.int32) if faces else np.zeros((0, 3), np.int32)
    return verts, F, np.column_stack([jj, ii])


def _grey8(texture: np.ndarray | None, shape) -> np.ndarray:
    if texture is None or not np.isfinite(texture).any():
        return np.full(shape, 160, np.uint8)
    t = np.asarray(texture, float)
    lo, hi = np.nanpercentile(t, [1, 99])
    g = np.clip((t - lo) / max(hi - lo, 1e-9) * 255.0, 0, 255)
    return np.where(np.isfinite(g), g, 0).astype(np.uint8)


def _atomic(path: Path, write) -> None:
    with atomic_file(path) as tmp:
        write(tmp)


def write_ply(path, verts: np.ndarray, faces: np.ndarray, grey: np.ndarray) -> None:
    """Binary little-endian PLY with per-vertex RGB (grey) colours."""
    header = ("ply\nformat binary_little_endian 1.0\ncomment nkauto terrain mesh (world metres)\n"
              f"element vertex {len(verts)}\nproperty float x\nproperty float y\nproperty float z\n"
              "property uchar red\nproperty uchar green\nproperty uchar blue\n"
              f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n")
    vdt = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")])
    v = np.empty(len(verts), vdt)
    v["x"], v["y"], v["z"] = verts[:, 0], verts[:, 1], verts[:, 2]
    v["r"] = v["g"] = v["b"] = grey
    fdt = np.dtype([("n", "u1"), ("i", "<i4", (3,))])
    f = np.empty(len(faces), fdt)
    f["n"] = 3
    f["i"] = faces

    def write(tmp: Path):
        with open(tmp, "wb") as fh:
            fh.write(header.encode("ascii"))
            fh.write(v.tobytes())
            fh.write(f.tobytes())
    _atomic(Path(path), write)


def write_obj(path, verts: np.ndarray, faces: np.ndarray, cells: np.ndarray, grid_shape, texture8: np.ndarray) -> None:
    """OBJ + MTL + PNG texture map (the DEM's grey levels; ``vt`` = the cell's place in the grid)."""
    path = Path(path)
    ny, nx = grid_shape
    png, mtl = path.with_suffix(".png"), path.with_suffix(".mtl")
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(texture8[::-1]))  # image rows top-down, vt bottom-up
    _atomic(png, lambda tmp: tmp.write_bytes(buf.tobytes()))
    _atomic(mtl, lambda tmp: tmp.write_text(f"newmtl terrain\nKa 1 1 1\nKd 1 1 1\nmap_Kd {png.name}\n"))
    uv = np.column_stack([(cells[:, 1] + 0.5) / nx, (cells[:, 0] + 0.5) / ny])

    def write(tmp: Path):
        with open(tmp, "w") as fh:
            fh.write(f"# nkauto terrain mesh (world metres)\nmtllib {mtl.name}\nusemtl terrain\n")
            np.savetxt(fh, verts, fmt="v %.4f %.4f %.4f")
            np.savetxt(fh, uv, fmt="vt %.6f %.6f")
            fi = faces + 1
            np.savetxt(fh, np.column_stack([fi[:, 0], fi[:, 0], fi[:, 1], fi[:, 1], fi[:, 2], fi[:, 2]]),
                       fmt="f %d/%d %d/%d %d/%d")
    _atomic(path, write)


def write_mesh(path, heights: np.ndarray, origin, resolution_m: float, texture: np.ndarray | None = None,
               max_step_m: float | None = None) -> tuple[int, int]:
    """Write the mesh as .ply or .obj (by suffix); returns (vertices, faces)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".ply", ".obj"):
        raise UserError(f"{path}: the mesh must be a .ply or an .obj file")
    step = 10.0 * resolution_m if max_step_m is None else max_step_m
    verts, faces, cells = dem_mesh(heights, origin, resolution_m, step)
    tex8 = _grey8(texture, np.asarray(heights).shape)
    if suffix == ".ply":
        write_ply(path, verts, faces, tex8[cells[:, 0], cells[:, 1]])
    else:
        write_obj(path, verts, faces, cells, np.asarray(heights).shape, tex8)
    return len(verts), len(faces)
