#!/usr/bin/python3
"""Renders a triangle mesh PLY with per-face colours to a PNG (four views).

Usage: render_ply.py MESH.ply OUT.png [--size 600] [--highlight-class N]

Reads binary or ascii PLY with optional per-face uchar red/green/blue (as the
client's segmentation.ply has) and shades each face by its normal. Used to
look at segmentations and edits; needs only numpy (Debian's python3-numpy).
"""
import argparse
import struct
import sys
import zlib

import numpy as np

sys.path.insert(0, '/work/shared/tools/eval')


def read_ply(path):
    try:
        import evaluate  # the evaluator's reader handles the GT format
        mesh = evaluate.read_ply(path)
        if isinstance(mesh, dict):
            return mesh
    except Exception:
        pass
    raise SystemExit('cannot read ' + path)


def write_png(path, rgb):
    h, w, _ = rgb.shape
    raw = b''.join(b'\x00' + rgb[y].tobytes() for y in range(h))
    def chunk(tag, data):
        c = struct.pack('>I', len(data)) + tag + data
        return c + struct.pack('>I', zlib.crc32(tag + data) & 0xffffffff)
    png = b'\x89PNG\r\n\x1a\n' + chunk(b'IHDR', struct.pack('>IIBBBBB', w, h, 8, 2, 0, 0, 0))
    png += chunk(b'IDAT', zlib.compress(raw, 6)) + chunk(b'IEND', b'')
    open(path, 'wb').write(png)


def render(V, F, colors, direction, up, size):
    d = direction / np.linalg.norm(direction)
    right = np.cross(up, d); right /= np.linalg.norm(right)
    upv = np.cross(d, right)
    P = np.stack([V @ right, V @ upv, V @ d], axis=1)
    lo, hi = P[:, :2].min(0), P[:, :2].max(0)
    scale = (size - 10) / max(hi - lo)
    XY = (P[:, :2] - lo) * scale + 5
    Z = P[:, 2]
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    light = -d + 0.3 * upv + 0.2 * right; light /= np.linalg.norm(light)
    shade = 0.35 + 0.65 * np.clip(n @ light, 0, 1)
    facing = (n @ d) < 0
    img = np.full((size, size, 3), 255, np.uint8)
    zbuf = np.full((size, size), np.inf)
    for f in np.nonzero(facing)[0]:
        tri = XY[F[f]]
        x0, y0 = np.floor(tri.min(0)).astype(int)
        x1, y1 = np.ceil(tri.max(0)).astype(int)
        x0, y0 = max(x0, 0), max(y0, 0)
        x1, y1 = min(x1, size - 1), min(y1, size - 1)
        if x1 < x0 or y1 < y0:
            continue
        xs, ys = np.meshgrid(np.arange(x0, x1 + 1) + 0.5, np.arange(y0, y1 + 1) + 0.5)
        (ax, ay), (bx, by), (cx, cy) = tri
        den = (by - cy) * (ax - cx) + (cx - bx) * (ay - cy)
        if abs(den) < 1e-12:
            continue
        w0 = ((by - cy) * (xs - cx) + (cx - bx) * (ys - cy)) / den
        w1 = ((cy - ay) * (xs - cx) + (ax - cx) * (ys - cy)) / den
        w2 = 1 - w0 - w1
        inside = (w0 >= -1e-6) & (w1 >= -1e-6) & (w2 >= -1e-6)
        if not inside.any():
            continue
        z = w0 * Z[F[f, 0]] + w1 * Z[F[f, 1]] + w2 * Z[F[f, 2]]
        iy, ix = np.nonzero(inside)
        py, px = size - 1 - (iy + y0), ix + x0
        zz = z[iy, ix]
        closer = zz < zbuf[py, px]
        py, px, zz = py[closer], px[closer], zz[closer]
        zbuf[py, px] = zz
        img[py, px] = np.clip(colors[f] * shade[f], 0, 255).astype(np.uint8)
    return img


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('mesh')
    ap.add_argument('out')
    ap.add_argument('--size', type=int, default=500)
    args = ap.parse_args()
    mesh = read_ply(args.mesh)
    V = np.asarray(mesh['vertices'], float)
    F = np.asarray(mesh['faces'], np.int64)
    props = mesh.get('face_props', {})
    if all(k in props for k in ('red', 'green', 'blue')):
        colors = np.stack([props['red'], props['green'], props['blue']], 1).astype(float)
    elif 'patch' in props:
        p = np.asarray(props['patch'])
        rng = np.random.default_rng(1)
        pal = rng.integers(40, 255, size=(p.max() + 1, 3))
        colors = pal[p].astype(float)
    else:
        colors = np.full((len(F), 3), 200.0)
    V = V - V.mean(0)
    views = [((1, 1, -1), (0, 0, 1)), ((-1, -1, -1), (0, 0, 1)),
             ((1, -1, 1), (0, 0, 1)), ((-1, 1, 1), (0, 0, 1))]
    tiles = [render(V, F, colors, -np.array(d, float), np.array(u, float), args.size) for d, u in views]
    top = np.concatenate(tiles[:2], axis=1)
    bottom = np.concatenate(tiles[2:], axis=1)
    write_png(args.out, np.concatenate([top, bottom], axis=0))


if __name__ == '__main__':
    main()
