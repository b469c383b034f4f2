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


def tiff_cfa(make, model, w_, h, data, magic=42, le=True, extra=()):
    """A one-IFD TIFF-based vendor file (NEF, ARW, ORF, ...): Make, Model and one uncompressed 16-bit
    CFA strip, as those cameras' raw IFDs record it; `magic` 0x4f52 for ORF, 0x55 for RW2."""
    o = "<" if le else ">"
    E = sorted([(254, 4, [0]), (256, 4, [w_]), (257, 4, [h]), (258, 3, [16]), (259, 3, [1]), (262, 3, [32803]),
                (271, 2, make), (272, 2, model), (273, 4, [0]), (277, 3, [1]), (278, 4, [h]), (279, 4, [w_ * h * 2]),
                (33421, 3, [2, 2]), (33422, 1, [0, 1, 1, 2])] + list(extra))
    size = {1: 1, 2: 1, 3: 2, 4: 4}

    def enc(t, v):
        if t == 2:
            return v.encode() + b"\0"
        return b"".join(struct.pack(o + {1: "B", 3: "H", 4: "I"}[t], x) for x in v)

    ifd_len = 2 + 12 * len(E) + 4
    at = 8 + ifd_len
    ex, out_e = bytearray(), []
    for tag, t, v in E:
        b = enc(t, v)
        if len(b) <= 4:
            out_e.append((tag, t, len(b) // size[t], b.ljust(4, b"\0")))
        else:
            out_e.append((tag, t, len(b) // size[t], struct.pack(o + "I", at + len(ex))))
            ex += b + b"\0" * (len(b) & 1)
    strip = at + len(ex)
    out = bytearray((b"II" if le else b"MM") + struct.pack(o + "HI", magic, 8) + struct.pack(o + "H", len(E)))
    for tag, t, n, b in out_e:
        out += struct.pack(o + "HHI", tag, t, n) + (struct.pack(o + "I", strip) if tag == 273 else b)
    out += struct.pack(o + "I", 0) + ex
    for x in data:
        out += struct.pack(o + "H", x)
    return bytes(out)


w("fuzz_raw", "dng-rggb-8x6", b"\x02" + dng(8, 6, [[0, 1], [3, 2]], [64] * 4, 4095, [(i * 97) % 4096 for i in range(48)]))
w("fuzz_raw", "dng-bggr-6x4-rational-black",
  b"\x02" + dng(6, 4, [[2, 3], [1, 0]], [10.5, 11, 12, 13.25], 1023, [(i * 31) % 1024 for i in range(24)], "Acme Cam 1"))

RAW = "../shared/data/raw/"
if os.path.isdir(RAW):
    crw = open(RAW + "imagemeta_CanonEOSD30.CRW", "rb").read()

    def ciff(h):
        """A CIFF heap rebuilt with the image data (0x2005) cut to 12 KB (the least that still passes
        raw_guard's bound for a 2224 x 1456 sensor at 256 samples a byte) and the JPEG (0x2007) to 64 bytes."""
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
                data = data[:12288 if tag == 0x2005 else 64]
            recs.append(struct.pack("<HII", tag, len(data), len(out)))
            out += data
            if len(out) & 1:
                out += b"\0"
        doff = len(out)
        return bytes(out + struct.pack("<H", len(recs)) + b"".join(recs) + struct.pack("<I", doff))

    hlen = struct.unpack("<I", crw[2:6])[0]
    w("fuzz_raw", "crw-eos-d30-image-cut-to-12k", b"\x00" + crw[:hlen] + ciff(crw[hlen:]))
    # The first 24 KB: its 756 x 504 image passes raw_guard's 32 samples a byte (4 KB would not),
    # and its image data starts inside (at byte 19712).
    w("fuzz_raw", "kdc-dc50-first-24k", b"\x01" + open(RAW + "rawpy_RAW_KODAK_DC50.KDC", "rb").read()[:24576])

# Seeds of the other families rawler dispatches to (each at most a few KB; the first byte as above):
# TIFF-based vendor files, one per decoder rawler picks by Make.
CFA = [(i * 97) % 4096 for i in range(48)]
for name, make, model, kw in [
        ("nef-nikon-d100", "NIKON CORPORATION", "NIKON D100", {}),
        ("nrw-nikon-coolpix-p6000", "NIKON", "COOLPIX P6000", {}),
        ("cr2-canon-eos-1000d", "Canon", "Canon EOS 1000D", {}),
        ("arw-sony-dslr-a100", "SONY", "DSLR-A100", {}),
        ("orf-olympus-e1", "OLYMPUS IMAGING CORP.", "E-1", {"magic": 0x4f52}),
        ("pef-pentax-istd", "PENTAX Corporation", "PENTAX *ist D", {}),
        ("rw2-panasonic-dmc-g1", "Panasonic", "DMC-G1", {"magic": 0x55}),
        ("srw-samsung-nx10", "SAMSUNG", "NX10", {}),
        ("erf-epson-r-d1", "SEIKO EPSON CORP.", "R-D1", {}),
        ("mef-mamiya-zd", "Mamiya-OP Co.,Ltd.", "MAMIYA ZD", {"le": False}),
        ("iiq-phase-one-h25", "Phase One A/S", "H 25", {}),
        ("3fr-hasselblad", "Hasselblad", "Hasselblad 500 mech.", {}),
        ("dcr-kodak-dcs560c", "Kodak", "DCS560C", {}),
        ("dcs-kodak-eosdcs3c", "KODAK", "EOSDCS3C        FILE VERSION 3", {})]:
    w("fuzz_raw", "tiff-" + name, b"\x03" + tiff_cfa(make, model, 8, 6, CFA, **kw))

# Minolta MRW: the MRM header, PRD (16 x 8, packed 12-bit), WBG and TTW blocks (the TTW block a
# big-endian TIFF naming the camera), then the packed samples.
ttw = tiff_cfa("Minolta Co., Ltd.", "DiMAGE 7", 16, 8, [], le=False)
prd = b"\0PRD" + struct.pack(">I", 24) + b"27820001" + struct.pack(">HHHH", 8, 16, 8, 16) + bytes([12, 12, 0x59, 0, 0, 1, 0, 0])
wbg = b"\0WBG" + struct.pack(">I", 12) + bytes(4) + struct.pack(">HHHH", 474, 256, 256, 398)
ttwb = b"\0TTW" + struct.pack(">I", len(ttw)) + ttw
blocks = prd + wbg + ttwb
w("fuzz_raw", "mrw-dimage7-16x8", b"\x01" + b"\0MRM" + struct.pack(">I", len(blocks)) + blocks
  + bytes((i * 53) & 0xff for i in range(16 * 8 * 3 // 2)))

# Apple QuickTake: height, width at byte 544, then the coded data from byte 736 (100: "qktk",
# 150: "qktn" with byte 5 zero).
for magic, name in [(b"qktk", "qtk-100-64x48"), (b"qktn", "qtk-150-64x48")]:
    q = bytearray(magic + bytes(4))
    q = q.ljust(544, b"\0") + struct.pack(">HHIH", 48, 64, 0, 0)
    q = q.ljust(736, b"\0") + bytes((i * 37 + 11) & 0xff for i in range(512))
    w("fuzz_raw", name, b"\x01" + bytes(q))

# ARRI: "ARRI", data offset at byte 8, width and height at 20 and 24 (little-endian), white balance
# floats at 100, the model at 668, a header of 0xa98 bytes, then 16 x 8 12-bit samples.
a = bytearray(0xa98)
a[0:4] = b"ARRI"
a[8:12] = struct.pack("<I", 0xa98)
a[20:28] = struct.pack("<II", 16, 8)
a[100:112] = struct.pack("<fff", 1.5, 1.0, 1.8)
a[0x74:0x78] = struct.pack("<I", 800)
a[668:673] = b"ALEXA"
w("fuzz_raw", "ari-alexa-16x8", b"\x01" + bytes(a) + bytes((i * 29) & 0xff for i in range(16 * 8 * 3 // 2)))

# Refused before rawler runs: Fujifilm RAF, Sigma X3F, Canon CR3 (an ISO media file of brand crx),
# and other ISO media files rawler would parse as CR3 (any file whose first box is a moov), and
# EXIF JPEGs (rawler's Minolta DiMAGE G600 path).
w("fuzz_raw", "refused-raf", b"\x02" + b"FUJIFILMCCD-RAW 0201FF383501" + bytes(100))
w("fuzz_raw", "refused-x3f", b"\x02" + b"FOVb" + struct.pack("<I", 0x00040003) + bytes(120))


def box(typ, payload):
    return struct.pack(">I", 8 + len(payload)) + typ + payload


stco = box(b"co64", bytes(4) + struct.pack(">IQ", 1, 64))
stsz = box(b"stsz", bytes(4) + struct.pack(">III", 0, 1, 16))
trak = box(b"trak", box(b"mdia", box(b"minf", box(b"stbl", stsz + stco))))
moov = box(b"moov", box(b"mvhd", bytes(100)) + trak)
w("fuzz_raw", "refused-cr3", b"\x02" + box(b"ftyp", b"crx " + bytes(4) + b"crx isom") + moov + box(b"mdat", bytes(32)))
w("fuzz_raw", "refused-bmff-moov-first", b"\x02" + moov + box(b"mdat", bytes(32)))
exif = tiff_cfa("Konica Minolta Photo Imaging, Inc.", "DiMAGE G600", 8, 6, [], le=False)
app1 = b"Exif\0\0" + exif
w("fuzz_raw", "refused-jpeg-exif-g600", b"\x02" + b"\xff\xd8\xff\xe1" + struct.pack(">H", 2 + len(app1)) + app1
  + b"\xff\xd9")

# Kodak KDC with the KdcWidth / KdcLength / KdcOffset tags (the decoder for the P712 and the
# EasyShare models): (0 + 80) x (0 + 70) 12-bit samples at KdcOffset[4] + KdcOffset[12].
def kdc(off):
    return tiff_cfa("EASTMAN KODAK COMPANY", "KODAK P712 ZOOM DIGITAL CAMERA", 8, 6, [],
                    extra=[(0xfd00, 4, [0]), (0xfd01, 4, [0]), (0xfd04, 4, [0] * 12 + [off])])


k = kdc(len(kdc(0)))
w("fuzz_raw", "kdc-p712-size-tags-80x70", b"\x01" + k + bytes((i * 41) & 0xff for i in range(80 * 70 * 3 // 2)))
