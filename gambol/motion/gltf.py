"""glTF 2.0 binary (.glb) export: the skeleton as a node tree (one node per MJCF body, named after it) whose
meshes are the body's capsules, boxes and spheres, the props (ball, box) as their own top-level nodes, and one
animation (`gambol`) with a translation and a rotation channel per node, sampled at the export's frame times.

glTF is Y-up, metres, right-handed: every position and rotation is turned from gambol's Z-up frame by
gambol.motion.rot.G2Y (gambol (x, y, z) -> glTF (x, z, -y)); Blender's importer turns it back, so an
imported node stands where gambol's body was. Node translations are relative to the parent node and
recomputed every frame from the recorded world poses, so the file reproduces the bodies exactly (also for a
joint whose hinge anchor is not the body origin).
"""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path
from typing import Any

import numpy as np

from .rot import G2Y, mat_to_quat, quat_to_mat
from .skeleton import Geom, Skeleton

FLOAT, USHORT, UINT = 5126, 5123, 5125
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963


# =================================================================================================
# meshes
# =================================================================================================
def _sphere_part(radius: float, z0: float, rings: int, segs: int, top: bool) -> tuple[list, list]:
    verts, norms = [], []
    for r in range(rings + 1):
        phi = (r / rings) * (math.pi / 2)
        for s in range(segs + 1):
            th = 2 * math.pi * s / segs
            nz = math.sin(phi) if top else -math.sin(phi)
            c = math.cos(phi)
            n = (c * math.cos(th), c * math.sin(th), nz)
            verts.append((radius * n[0], radius * n[1], z0 + radius * n[2]))
            norms.append(n)
    return verts, norms


def _grid_indices(base: int, rows: int, cols: int, flip: bool) -> list[tuple[int, int, int]]:
    out = []
    for r in range(rows):
        for s in range(cols):
            a = base + r * (cols + 1) + s
            b, c, d = a + 1, a + cols + 1, a + cols + 2
            out += [(a, c, b), (b, c, d)] if not flip else [(a, b, c), (b, d, c)]
    return out


def geom_mesh(g: Geom, segs: int = 16, rings: int = 6) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(positions (n, 3), normals (n, 3), triangles (m, 3)) of a geom, in its body's frame (gambol axes)."""
    verts: list[Any] = []
    norms: list[Any] = []
    tris: list[tuple[int, int, int]] = []
    if g.kind in ("capsule", "cylinder", "sphere", "ellipsoid"):
        radius = float(g.size[0])
        half = float(g.size[1]) if g.kind in ("capsule", "cylinder") else 0.0
        if g.kind in ("capsule", "sphere", "ellipsoid"):
            for top in (True, False):
                v, n = _sphere_part(radius, half if top else -half, rings, segs, top)
                base = len(verts)
                verts += v
                norms += n
                tris += _grid_indices(base, rings, segs, flip=top)
        base = len(verts)
        for z in (-half, half):  # the side wall
            for s in range(segs + 1):
                th = 2 * math.pi * s / segs
                verts.append((radius * math.cos(th), radius * math.sin(th), z))
                norms.append((math.cos(th), math.sin(th), 0.0))
        if half > 0:  # counter-clockwise seen from outside
            tris += _grid_indices(base, 1, segs, flip=True)
        if g.kind == "cylinder":
            for z, sign in ((-half, -1.0), (half, 1.0)):
                c = len(verts)
                verts.append((0.0, 0.0, z))
                norms.append((0.0, 0.0, sign))
                for s in range(segs + 1):
                    th = 2 * math.pi * s / segs
                    verts.append((radius * math.cos(th), radius * math.sin(th), z))
                    norms.append((0.0, 0.0, sign))
                for s in range(segs):
                    tris.append((c, c + 1 + s, c + 2 + s) if sign > 0 else (c, c + 2 + s, c + 1 + s))
        p = np.array(verts, dtype=float)
        if g.kind == "ellipsoid":
            p = p / radius * g.size[:3]
    else:  # box: 6 faces, 4 vertices each (flat normals)
        h = g.size[:3]
        for axis in range(3):
            for sign in (-1.0, 1.0):
                n = np.zeros(3)
                n[axis] = sign
                u, w = [a for a in range(3) if a != axis]
                base = len(verts)
                for du, dw in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                    v = n * h
                    v = v.copy()
                    v[u] = du * h[u]
                    v[w] = dw * h[w]
                    verts.append(tuple(v))
                    norms.append(tuple(n))
                a, b, c, d = base, base + 1, base + 2, base + 3
                # counter-clockwise seen from outside: u x w must point along n
                if np.cross(np.eye(3)[u], np.eye(3)[w]) @ n > 0:
                    tris += [(a, b, c), (a, c, d)]
                else:
                    tris += [(a, c, b), (a, d, c)]
        p = np.array(verts, dtype=float)
    nrm = np.array(norms, dtype=float)
    r = quat_to_mat(g.quat)
    return p @ r.T + g.pos, nrm @ r.T, np.array(tris, dtype=np.uint32)


# =================================================================================================
# the file
# =================================================================================================
class _Bin:
    def __init__(self) -> None:
        self.data = bytearray()
        self.views: list[dict[str, Any]] = []
        self.accessors: list[dict[str, Any]] = []

    def add(self, arr: np.ndarray, ctype: int, kind: str, target: int | None = None,
            minmax: bool = False) -> int:
        while len(self.data) % 4:
            self.data.append(0)
        raw = np.ascontiguousarray(arr).tobytes()
        view: dict[str, Any] = {"buffer": 0, "byteOffset": len(self.data), "byteLength": len(raw)}
        if target is not None:
            view["target"] = target
        self.data += raw
        self.views.append(view)
        count = int(arr.shape[0])
        acc: dict[str, Any] = {"bufferView": len(self.views) - 1, "componentType": ctype, "count": count,
                               "type": kind}
        if minmax:
            a2 = arr.reshape(count, -1).astype(float)
            acc["min"] = [float(x) for x in a2.min(axis=0)]
            acc["max"] = [float(x) for x in a2.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1


def _yup_quat(r: np.ndarray) -> list[float]:
    """glTF rotation (x, y, z, w) of a gambol-frame rotation matrix."""
    q = mat_to_quat(G2Y @ r @ G2Y.T)
    return [float(q[1]), float(q[2]), float(q[3]), float(q[0])]


def write_glb(path: str | Path, skeleton: Skeleton, times: np.ndarray, frames: Any, *,
              prop_names: list[str] | None = None, progress: Any = None) -> dict[str, Any]:
    """``frames`` yields (bone positions, bone rotations, prop positions, prop rotations) per time (gambol frame,
    world). Returns {frames, nodes, meshes, bytes}."""
    sk = skeleton
    props = [p for p in sk.props if prop_names is None or p.name in prop_names]
    n_b, n_p = len(sk.bones), len(props)
    n = len(times)
    trans = np.zeros((n_b + n_p, n, 3), dtype=np.float32)
    rots = np.zeros((n_b + n_p, n, 4), dtype=np.float32)
    k = 0
    for k, (bp, br, pp, pr) in enumerate(frames):
        for i, b in enumerate(sk.bones):
            if b.parent < 0:
                t, r = bp[i], br[i]
            else:
                rp = br[b.parent]
                t, r = rp.T @ (bp[i] - bp[b.parent]), rp.T @ br[i]
            trans[i, k] = G2Y @ t
            rots[i, k] = _yup_quat(r)
        for j in range(n_p):
            trans[n_b + j, k] = G2Y @ pp[j]
            rots[n_b + j, k] = _yup_quat(pr[j])
        if progress:
            progress(k + 1)
    if n and k + 1 != n:
        raise ValueError(f"got {k + 1} frames for {n} times")
    # neighbouring quaternions on the same hemisphere, or LINEAR (slerp) interpolation takes the long way
    for q in rots:
        for f in range(1, n):
            if float(np.dot(q[f], q[f - 1])) < 0:
                q[f] = -q[f]

    binbuf = _Bin()
    materials: list[dict[str, Any]] = []
    mat_index: dict[tuple[float, ...], int] = {}
    meshes: list[dict[str, Any]] = []

    def mesh_for(name: str, geoms: list[Geom]) -> int | None:
        prims = []
        for g in geoms:
            p, nr, tri = geom_mesh(g)
            key = tuple(round(float(c), 4) for c in g.rgba)
            if key not in mat_index:
                mat_index[key] = len(materials)
                materials.append({"name": f"rgba_{len(materials)}", "pbrMetallicRoughness": {
                    "baseColorFactor": [float(c) for c in g.rgba], "metallicFactor": 0.0, "roughnessFactor": 0.8}})
            pa = binbuf.add((p @ G2Y.T).astype(np.float32), FLOAT, "VEC3", ARRAY_BUFFER, minmax=True)
            na = binbuf.add((nr @ G2Y.T).astype(np.float32), FLOAT, "VEC3", ARRAY_BUFFER)
            ia = binbuf.add(tri.reshape(-1).astype(np.uint32), UINT, "SCALAR", ELEMENT_ARRAY_BUFFER)
            prims.append({"attributes": {"POSITION": pa, "NORMAL": na}, "indices": ia,
                          "material": mat_index[key]})
        if not prims:
            return None
        meshes.append({"name": name, "primitives": prims})
        return len(meshes) - 1

    nodes: list[dict[str, Any]] = []
    for i, b in enumerate(sk.bones):
        node: dict[str, Any] = {"name": b.name, "translation": [float(x) for x in trans[i, 0]] if n else [0, 0, 0],
                                "rotation": [float(x) for x in rots[i, 0]] if n else [0, 0, 0, 1]}
        if b.children:
            node["children"] = list(b.children)
        m = mesh_for(b.name, b.geoms)
        if m is not None:
            node["mesh"] = m
        nodes.append(node)
    for j, p in enumerate(props):
        node = {"name": p.name, "translation": [float(x) for x in trans[n_b + j, 0]] if n else [0, 0, 0],
                "rotation": [float(x) for x in rots[n_b + j, 0]] if n else [0, 0, 0, 1]}
        m = mesh_for(p.name, p.geoms)
        if m is not None:
            node["mesh"] = m
        nodes.append(node)

    animations = []
    if n:
        t_acc = binbuf.add((times - times[0]).astype(np.float32), FLOAT, "SCALAR", minmax=True)
        samplers, channels = [], []
        for node_i in range(n_b + n_p):
            for path_name, arr, kind in (("translation", trans[node_i], "VEC3"), ("rotation", rots[node_i], "VEC4")):
                out = binbuf.add(arr, FLOAT, kind)
                samplers.append({"input": t_acc, "output": out, "interpolation": "LINEAR"})
                channels.append({"sampler": len(samplers) - 1, "target": {"node": node_i, "path": path_name}})
        animations.append({"name": "gambol", "samplers": samplers, "channels": channels})

    while len(binbuf.data) % 4:
        binbuf.data.append(0)
    doc: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": "gambol export"},
        "scene": 0,
        "scenes": [{"name": sk.character, "nodes": [0, *range(n_b, n_b + n_p)]}],
        "nodes": nodes, "meshes": meshes, "materials": materials,
        "buffers": [{"byteLength": len(binbuf.data)}], "bufferViews": binbuf.views, "accessors": binbuf.accessors,
        "extras": {"gambol": {"start_time": float(times[0]) if n else 0.0, "up": "Y", "units": "m",
                              "from_gambol": "(x, y, z) -> (x, z, -y)"}},
    }
    if animations:
        doc["animations"] = animations
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    total = 12 + 8 + len(js) + 8 + len(binbuf.data)
    with open(path, "wb") as fh:
        fh.write(struct.pack("<4sII", b"glTF", 2, total))
        fh.write(struct.pack("<I4s", len(js), b"JSON"))
        fh.write(js)
        fh.write(struct.pack("<I4s", len(binbuf.data), b"BIN\x00"))
        fh.write(bytes(binbuf.data))
    return {"frames": n, "nodes": len(nodes), "meshes": len(meshes), "bytes": total}
