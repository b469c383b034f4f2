#!/usr/bin/env python3
"""The seed paper's reconstruction done the way its public code does it, for a side-by-side
timing against penumbra on the same problem: the transfer times the inverse-FFT basis as one
dense complex matrix B (N x K/2 frequencies), the real system B^T B + lambda D^-1 inverted
explicitly, the estimate Sigma B^T y for each colour channel, and the views synthesised from the
coefficients.

Usage: python3 benches/baseline_numpy.py PROBLEM_DIR   (written by `penumbra bench --baseline`)
Prints one JSON line: {"seconds": ..., "psnr_db": ..., "components": ...}.
Conventions (same as penumbra's src/basis): column k of B is Re / Im of
G(k, n) exp(2 pi i (f_u du iu + f_v dv jv)), G(k, n) = sum_x W(n, x) exp(2 pi i (kx i / Px + ky j / Py)).
"""
import json
import sys
import time

import numpy as np


def main(d):
    p = json.load(open(f"{d}/problem.json"))
    W = np.load(f"{d}/weights.npy")
    F = np.load(f"{d}/freqs.npy")
    Y = np.load(f"{d}/observation.npy")
    T = np.load(f"{d}/truth_views.npy")
    t0 = time.perf_counter()
    nx, ny, dx, dy = p["wall"]["nx"], p["wall"]["ny"], p["wall"]["dx"], p["wall"]["dy"]
    mx, my = p["scene"]["nx"], p["scene"]["ny"]
    px, py = p["scene_pad"]
    kx, ky, fu, fv, var, with_sin = F.T
    with_sin = with_sin.astype(bool)
    ii, jj = np.meshgrid(np.arange(mx), np.arange(my))
    ii, jj = ii.ravel(), jj.ravel()
    E = np.exp(2j * np.pi * (np.outer(ii, kx) / px + np.outer(jj, ky) / py))  # M x Kc
    iu = np.arange(nx * ny) % nx
    jv = np.arange(nx * ny) // nx
    phase = np.exp(2j * np.pi * (np.outer(iu * dx, fu) + np.outer(jv * dy, fv)))  # N x Kc
    Bc = (W @ E) * phase  # dense complex B
    B = np.hstack([Bc.real, Bc.imag[:, with_sin]])
    d = np.concatenate([var, var[with_sin]])
    A = B.T @ B + p["lambda"] * np.diag(1.0 / d)
    Sigma = np.linalg.inv(A)  # explicit inverse, as the paper's code
    coef = Sigma @ (B.T @ Y.T)  # K x C
    kc = len(kx)
    a = coef[:kc]
    b = np.zeros_like(a)
    b[with_sin] = coef[kc:]
    views = []
    for n in p["view_cells"]:
        th = 2 * np.pi * (np.outer(ii, kx) / px + np.outer(jj, ky) / py + (n % nx) * dx * fu + (n // nx) * dy * fv)
        v = np.cos(th) @ a + np.sin(th) @ b  # M x C
        views.append(v.T.ravel())
    seconds = time.perf_counter() - t0
    peak = T.max() - T.min()
    psnr = [10 * np.log10(peak**2 / np.mean((np.asarray(v) - t) ** 2)) for v, t in zip(views, T)]
    print(json.dumps({"seconds": seconds, "psnr_db": float(np.mean(psnr)), "components": int(p["components"])}))


if __name__ == "__main__":
    main(sys.argv[1])
