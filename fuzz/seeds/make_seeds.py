#!/usr/bin/env python3
"""Writes the hand-made seed inputs of each fuzz target into fuzz/seeds/<target>/ (run from the
repository root; needs numpy, and ../shared/data/raw for the RAW seeds). The seeds come from the
repository's own files (calibration/, fixtures/, the rigs and sessions of tests/) and, for RAW,
from cut-down copies of the real camera files in ../shared/data/raw (headers and directories
kept, image data cut to a few KB) plus tiny DNGs written like src/formats/dng.rs writes them."""
import io, json, os, struct

import numpy as np

S = "fuzz/seeds/"


def w(target, name, data):
    os.makedirs(S + target, exist_ok=True)
    with open(S + target + "/" + name, "w" if isinstance(data, str) else "wb") as f:
        f.write(data)


# --- rigs
for f in ["paper-rig.json", "small-rig.json"]:
    w("fuzz_rig", "calibration-" + f, open("calibration/" + f).read())
w("fuzz_rig", "tests-tiny-rig.json", """{"name":"tiny","units":"inches","distance":45,
  "wall":{"width":36,"height":24,"cells":[30,20]},"scene":{"width":14,"height":14,"cells":[8,8]},
  "depth_range":[0,0.5],
  "occluders":[{"type":"sphere_cloud","count":12,"radius":1.2,"min":[-8,-6,15],"max":[8,6,30],"seed":2}]}""")
w("fuzz_rig", "every-occluder.json", json.dumps({
    "name": "every-occluder", "units": "metres", "distance": 2.0, "emitter_directivity": 1.0, "visibility_supersample": 2,
    "wall": {"width": 1.0, "height": 0.8, "center": [0.1, 0], "cells": [8, 6]},
    "scene": {"width": 0.5, "height": 0.5, "cells": [3, 3]}, "depth_range": [0.1, 0.3],
    "occluders": [
        {"type": "sphere", "center": [0, 0, 1], "radius": 0.1},
        {"type": "pinspeck", "center": [0.1, 0, 0.8], "radius": 0.05},
        {"type": "pinholes", "z": 0.5, "holes": [{"center": [0, 0], "radius": 0.05}], "extent": [-1, 1, -1, 1]},
        {"type": "box", "min": [-0.1, -0.1, 0.3], "max": [0.1, 0.1, 0.4]},
        {"type": "polygon", "vertices": [[0, 0, 1.2], [0.2, 0, 1.2], [0.2, 0.1, 1.2], [0.1, 0.1, 1.2], [0.1, 0.2, 1.2], [0, 0.2, 1.2]]},
        {"type": "plant", "center": [0, 0, 1.0], "radius": 0.3, "depth": 0.1, "leaves": 5, "leaf_length": 0.1,
         "leaf_width": 0.05, "stem_width": 0.01, "seed": 1},
        {"type": "sphere_cloud", "count": 3, "radius": 0.02, "min": [-0.2, -0.2, 0.5], "max": [0.2, 0.2, 1.5]}]}))
w("fuzz_rig", "mesh.json", json.dumps({
    "units": "inches", "distance": 10, "wall": {"width": 4, "height": 4, "cells": [4, 4]},
    "scene": {"width": 2, "height": 2, "cells": [2, 2]}, "depth_range": [0, 0],
    "occluders": [{"type": "mesh", "obj": "leaf.obj", "scale": 0.5, "translate": [0, 0, 5]}]}))

# --- scenes
w("fuzz_scene", "two-squares.scene.json", open("fixtures/two-squares.scene.json").read())
w("fuzz_scene", "textured.scene.json", json.dumps({
    "name": "t", "background": [0.1, 0.2, 0.3],
    "planes": [{"depth": 0.2, "center": [0, 0], "size": [2, 1], "texture": "tex.png", "color": [1, 1, 1], "brightness": 0.5},
               {"depth": 0, "size": [1, 1], "color": [0, 1, 0]}]}))

# --- session manifests (the hand-written session of tests/session.rs, and every optional field)
small = json.loads("""{"units":"inches","distance":45,"wall":{"width":36,"height":24,"cells":[6,4]},
  "scene":{"width":14,"height":14,"cells":[2,2]},"depth_range":[0,0.5],
  "occluders":[{"type":"sphere","center":[0,0,20],"radius":3}]}""")
frames = [{"role": "dark", "file": "dark.npy"}] + [
    {"role": "impulse", "row": r, "col": c, "file": f"imp-{r}-{c}.npy"} for r in (0, 1) for c in (0, 1)]
m = {"format": "penumbra-session/1", "rig": small, "camera": {"backend": "recorded"},
     "wall_corners": [[4, 27], [36, 28], [37, 2], [3, 3]],
     "impulse_grid": {"lcd": [20, 20], "origin": [0, 0], "pitch": [10, 10], "cell": [10, 10]}, "frames": frames}
w("fuzz_session", "tests-hand-session.json", json.dumps(m, indent=1))
m2 = dict(m)
m2.update({"camera": {"backend": "command", "command": "cam {path}", "exposure_s": 5.0, "frames_per_position": 2},
           "display": {"backend": "window", "monitor": 0, "fullscreen": False, "window_size": [20, 20], "settle_ms": 10},
           "ignore": [[20, 18, 25, 23]], "threshold": {"method": "otsu", "level": 0.4, "despeckle": False},
           "frames": frames + [{"role": "background", "file": "bg.dng", "exposure_s": 5.0},
                               {"role": "capture", "file": "cap/c.dng", "exposure_s": 5.0}]})
w("fuzz_session", "every-field.json", json.dumps(m2))
m3 = dict(m)
m3["rig"] = "rig.json"
w("fuzz_session", "rig-path.json", json.dumps(m3))


# --- .npy arrays
def npy(a, fortran=False):
    b = io.BytesIO()
    np.save(b, np.asfortranarray(a) if fortran else a)
    return b.getvalue()


w("fuzz_npy", "f8-2x3.npy", npy(np.arange(6, dtype="<f8").reshape(2, 3)))
w("fuzz_npy", "f4-2x2x3.npy", npy(np.linspace(0, 1, 12, dtype="<f4").reshape(2, 2, 3)))
w("fuzz_npy", "u2-3x2.npy", npy(np.array([[0, 1], [65535, 7], [3, 4]], dtype="<u2")))
w("fuzz_npy", "u1-2x2.npy", npy(np.array([[0, 255], [1, 2]], dtype="u1")))
w("fuzz_npy", "i4-be-4.npy", npy(np.array([1, -2, 3, 4], dtype=">i4")))
w("fuzz_npy", "f8-fortran.npy", npy(np.arange(6, dtype="<f8").reshape(2, 3), True))
w("fuzz_npy", "c16-1.npy", npy(np.array([1 + 2j])))
w("fuzz_npy", "f8-nan.npy", npy(np.array([[np.nan, 1.0]])))


# --- RAW. The first byte of a fuzz_raw input picks the extension: 0 CRW, 1 KDC, 2 dng, 3 CR2.
def dng(w_, h, cfa, black, white, data, camera="penumbra simulator"):
    """An uncompressed 16-bit CFA DNG laid out as src/formats/dng.rs writes it."""
    make, _, model = camera.partition(" ")
    pattern = [1 if c == 3 else c for row in cfa for c in row]
    bypos = [black[cfa[r][c]] for r in range(2) for c in range(2)]
    bl = ("S", [int(b) for b in bypos]) if all(float(b).is_integer() for b in bypos) else ("R", [(round(b * 256), 256) for b in bypos])
    ident = [(1 if i % 4 == 0 else 0, 1) for i in range(9)]
    E = [(254, "L", [0]), (256, "L", [w_]), (257, "L", [h]), (258, "S", [16]), (259, "S", [1]), (262, "S", [32803]),
         (271, "A", make), (272, "A", model), (273, "L", [0]), (274, "S", [1]), (277, "S", [1]), (278, "L", [h]),
         (279, "L", [w_ * h * 2]), (284, "S", [1]), (305, "A", "penumbra"), (339, "S", [1]), (33421, "S", [2, 2]),
         (33422, "B", pattern), (50706, "B", [1, 4, 0, 0]), (50707, "B", [1, 1, 0, 0]), (50708, "A", "penumbra simulator"),
         (50710, "B", [0, 1, 2]), (50711, "S", [1]), (50713, "S", [2, 2]), (50714,) + bl, (50717, "L", [white]),
         (50721, "X", ident), (50728, "R", [(1, 1)] * 3), (50778, "S", [21])]
    T = {"B": 1, "A": 2, "S": 3, "L": 4, "R": 5, "X": 10}

    def enc(t, v):
        return {"B": lambda: bytes(v), "A": lambda: v.encode() + b"\0",
                "S": lambda: b"".join(struct.pack("<H", x) for x in v), "L": lambda: b"".join(struct.pack("<I", x) for x in v),
                "R": lambda: b"".join(struct.pack("<II", *x) for x in v), "X": lambda: b"".join(struct.pack("<ii", *x) for x in v)}[t]()

    def count(t, v):
        return len(v) + 1 if t == "A" else len(v)

    ifd = 2 + 12 * len(E) + 4
    extra = sum(len(enc(t, v)) + (len(enc(t, v)) & 1) for _, t, v in E if len(enc(t, v)) > 4)
    so = 8 + ifd + extra
    so += so & 1
    E = [(tag, t, [so]) if tag == 273 else (tag, t, v) for tag, t, v in E]
    out = bytearray(b"II" + struct.pack("<HI", 42, 8) + struct.pack("<H", len(E)))
    ex = bytearray()
    for tag, t, v in E:
        b = enc(t, v)
        out += struct.pack("<HHI", tag, T[t], count(t, v))
        if len(b) <= 4:
            out += b.ljust(4, b"\0")
        else:
            out += struct.pack("<I", 8 + ifd + len(ex))
            ex += b
            if len(ex) & 1:
                ex += b"\0"
    out += struct.pack("<I", 0) + ex
    out = out.ljust(so, b"\0")
    for x in data:
        out += struct.pack("<H", x)
    return bytes(out)


w("fuzz_raw", "dng-rggb-8x6", b"\x02" + dng(8, 6, [[0, 1], [3, 2]], [64] * 4, 4095, [(i * 97) % 4096 for i in range(48)]))
w("fuzz_raw", "dng-bggr-6x4-rational-black",
  b"\x02" + dng(6, 4, [[2, 3], [1, 0]], [10.5, 11, 12, 13.25], 1023, [(i * 31) % 1024 for i in range(24)], "Acme Cam 1"))

RAW = "../shared/data/raw/"
if os.path.isdir(RAW):
    crw = open(RAW + "imagemeta_CanonEOSD30.CRW", "rb").read()

    def ciff(h):
        """A CIFF heap rebuilt with the image data (0x2005) cut to 2 KB and the JPEG (0x2007) to 64 bytes."""
        doff = struct.unpack("<I", h[-4:])[0]
        n = struct.unpack("<H", h[doff:doff + 2])[0]
        out, recs = bytearray(), []
        for i in range(n):
            tag, size, off = struct.unpack("<HII", h[doff + 2 + 10 * i:doff + 12 + 10 * i])
            if tag & 0xC000 == 0x4000:  # value stored in the record itself
                recs.append(struct.pack("<HII", tag, size, off))
                continue
            data = h[off:off + size]
            if (tag >> 8) & 0x38 in (0x28, 0x30):  # a sub-heap
                data = ciff(data)
            elif tag in (0x2005, 0x2007):
                data = data[:2048 if tag == 0x2005 else 64]
            recs.append(struct.pack("<HII", tag, len(data), len(out)))
            out += data
            if len(out) & 1:
                out += b"\0"
        doff = len(out)
        return bytes(out + struct.pack("<H", len(recs)) + b"".join(recs) + struct.pack("<I", doff))

    hlen = struct.unpack("<I", crw[2:6])[0]
    w("fuzz_raw", "crw-eos-d30-image-cut-to-2k", b"\x00" + crw[:hlen] + ciff(crw[hlen:]))
    w("fuzz_raw", "kdc-dc50-first-4k", b"\x01" + open(RAW + "rawpy_RAW_KODAK_DC50.KDC", "rb").read()[:4096])
