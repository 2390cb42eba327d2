"""Road lookup and mesh -> grid conversion speed (thesis §2.2: constant-time grid lookup vs
triangle search; conversion linear in the input).

Prints, in one run:

1. time per height query on regular grid roads of 1e3, 1e5 and 1e7 cells (straight reference
   line, (u, v) queries; curved reference line, (x, y) queries through the spatial hash), for a
   wheel-path access pattern (stations increasing, lateral position random) and for uniformly
   random points, with the ratio largest/smallest grid (target <= 1.5: flat);
2. the naive mesh query (every triangle tested for every point) on the triangulation of the
   same grids, and its ratio to the grid lookup;
3. mesh -> grid rasterisation time for 1e4, 1e5 and 1e6 triangles (target: linear, >= 1e6
   triangles/s);
4. the expected section mean squares of a synthesised road (``like``: ``section_kernel``, four
   DTFTs per section) against evaluating every frequency's exponential over the record, on a
   10 m and a 505 m record (the Belgian block, the 2 in course), with their ratio and agreement.

Kernels are compiled (and cached) before timing. Run: ``.venv/bin/python benchmarks/roads.py``.
"""

from __future__ import annotations

import time

import numpy as np

from stochveh.terrain.road.grid import RegularGridRoad
from stochveh.terrain.road.mesh import grid_to_mesh, mesh_height_naive, mesh_to_grid
from stochveh.terrain.road.rdf import TriangleMesh

NV = 10  # long sections (the thesis's 10 track lines)
DU = 0.05
WIDTH = 4.0


def _best(fn, repeat=3):
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def _grid(cells: int, curved: bool) -> RegularGridRoad:
    nu = cells // NV
    rng = np.random.default_rng(0)
    z = rng.normal(0.0, 0.01, size=(nu, NV))
    v = np.linspace(-WIDTH / 2, WIDTH / 2, NV)
    if not curved:
        return RegularGridRoad(z, 0.0, DU, v)
    s = np.arange(nu) * DU
    phi = 0.3 * np.sin(s / 40.0)  # a winding road: radius >= 133 m
    seg = 0.5 * (phi[1:] + phi[:-1])
    x = np.concatenate(([0.0], np.cumsum(DU * np.cos(seg))))
    y = np.concatenate(([0.0], np.cumsum(DU * np.sin(seg))))
    return RegularGridRoad(z, 0.0, DU, v, x=x, y=y)


def _queries(road: RegularGridRoad, n: int, pattern: str, rng):
    if pattern == "path":
        u = np.sort(rng.uniform(0.0, road.length, n))
    else:
        u = rng.uniform(0.0, road.length, n)
    v = rng.uniform(-0.45 * WIDTH, 0.45 * WIDTH, n)
    return u, v


def lookup_table():
    n_q = 1_000_000
    rng = np.random.default_rng(1)
    sizes = [10**3, 10**5, 10**7]
    rows = {}
    warm = _grid(1000, True)
    warm.height_uv(np.zeros(10), np.zeros(10))
    warm.height(np.zeros(10), np.zeros(10))
    mesh_height_naive(grid_to_mesh(warm), np.zeros(2), np.zeros(2))
    print("1. Height lookup per query (1e6 queries, best of 3)")
    print(f"   {'cells':>9} {'uv path':>10} {'uv random':>10} {'xy curved path':>15} {'xy curved random':>17}"
          f" {'naive mesh':>12} {'naive/grid':>11}")
    for cells in sizes:
        straight = _grid(cells, False)
        curved = _grid(cells, True)
        res = {}
        for pattern in ("path", "random"):
            u, v = _queries(straight, n_q, pattern, rng)
            res[f"uv_{pattern}"] = _best(lambda: straight.height_uv(u, v)) / n_q
            uc, vc = _queries(curved, n_q, pattern, rng)
            x, y = curved.uv_to_xy(uc, vc)
            res[f"xy_{pattern}"] = _best(lambda: curved.height(x, y)) / n_q
        # naive baseline: every triangle of the triangulated grid tested per query
        mesh = grid_to_mesh(straight)
        n_naive = max(3, min(2000, int(2e8 // mesh.triangles.shape[0])))
        u, v = _queries(straight, n_naive, "random", rng)
        res["naive"] = _best(lambda: mesh_height_naive(mesh, u, v), repeat=1) / n_naive
        del mesh
        rows[cells] = res
        print(f"   {cells:9.0e} {res['uv_path'] * 1e9:8.1f}ns {res['uv_random'] * 1e9:8.1f}ns "
              f"{res['xy_path'] * 1e9:13.1f}ns {res['xy_random'] * 1e9:15.1f}ns {res['naive'] * 1e6:10.1f}us "
              f"{res['naive'] / res['uv_random']:11.0f}")
    lo, hi = rows[sizes[0]], rows[sizes[-1]]
    print("   ratio 1e7/1e3 cells: "
          + ", ".join(f"{k} {hi[k] / lo[k]:.2f}" for k in ("uv_path", "uv_random", "xy_path", "xy_random"))
          + f", naive {hi['naive'] / lo['naive']:.0f}")
    return rows


def conversion_table():
    print("2. Mesh -> grid rasterisation (triangles of a jittered regular triangulation, grid at the mesh spacing)")
    print(f"   {'triangles':>10} {'grid cells':>11} {'time':>9} {'triangles/s':>12}")
    rng = np.random.default_rng(2)
    out = {}
    small = _mesh(2000, rng)
    mesh_to_grid(small, 0.05)
    for n_tri in (10**4, 10**5, 10**6):
        mesh = _mesh(n_tri, rng)
        t = _best(lambda: mesh_to_grid(mesh, DU, DU, fill=False))
        grid = mesh_to_grid(mesh, DU, DU, fill=False)
        out[n_tri] = t
        print(f"   {mesh.triangles.shape[0]:10d} {grid.nu * grid.nv:11d} {t * 1e3:7.1f}ms {mesh.triangles.shape[0] / t:12.3g}")
    print(f"   time ratio 1e6/1e4 triangles: {out[10**6] / out[10**4]:.0f} (linear: 100)")
    return out


def _mesh(n_tri: int, rng) -> TriangleMesh:
    """A regular triangulation (2 triangles per cell, spacing DU) of about n_tri triangles with
    jittered interior nodes (so the rasteriser sees general triangles)."""
    ny = 41
    nx = max(2, n_tri // (2 * (ny - 1)) + 1)
    xs = np.arange(nx) * DU
    ys = np.linspace(-1.0, 1.0, ny)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    inner = np.zeros_like(X, dtype=bool)
    inner[1:-1, 1:-1] = True
    X = X + np.where(inner, rng.uniform(-0.2, 0.2, X.shape) * DU, 0.0)
    Y = Y + np.where(inner, rng.uniform(-0.2, 0.2, Y.shape) * (ys[1] - ys[0]), 0.0)
    nodes = np.column_stack([X.ravel(), Y.ravel(), 0.01 * np.sin(X.ravel())])
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    tris = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    return TriangleMesh(nodes, tris, 0.8)


def _section_kernel_direct(nu, du, record, bounds, a):
    """Reference: every frequency's detrended, enveloped exponential over the record, by blocks."""
    t = np.arange(record) * du
    x = np.vstack((np.ones(record), t - t.mean())).T
    masks = [(t >= lo - 1e-9) & (t <= hi + 1e-9) for lo, hi in zip(bounds[:-1], bounds[1:])]
    out = np.empty((len(masks), nu.size))
    for c0 in range(0, nu.size, 256):
        e = a[None, :] * np.exp(2j * np.pi * nu[c0:c0 + 256, None] * t[None, :])
        e -= (e @ x) / np.sum(x * x, axis=0) @ x.T
        for k, sel in enumerate(masks):
            c = e[:, sel] - e[:, sel].mean(axis=1, keepdims=True)
            out[k, c0:c0 + 256] = np.mean(c.real**2 + c.imag**2, axis=1)
    return out * (nu[1] - nu[0])


def section_kernel_table():
    from stochveh.terrain.road.like import section_kernel

    print("4. Expected section mean squares (like: section_kernel) vs direct evaluation per frequency")
    print(f"   {'record':>8} {'frequencies':>12} {'sections':>9} {'DTFT':>9} {'direct':>9} {'ratio':>7} {'max rel diff':>13}")
    for record, du, m in ((1001, 0.01, 2048), (10096, 0.05, 10095)):
        nu = np.arange(1, m // 2 + 1) / (m * du)
        t = np.arange(record) * du
        a = 0.5 + 0.5 * np.sin(np.pi * t / t[-1]) ** 2
        bounds = np.linspace(0.0, t[-1], 11)
        fast = _best(lambda: section_kernel(nu, du, record, bounds, a))
        slow = _best(lambda: _section_kernel_direct(nu, du, record, bounds, a), repeat=1)
        g, ref = section_kernel(nu, du, record, bounds, a), _section_kernel_direct(nu, du, record, bounds, a)
        print(f"   {record:8d} {nu.size:12d} {bounds.size - 1:9d} {fast * 1e3:7.1f}ms {slow * 1e3:7.0f}ms "
              f"{slow / fast:7.0f} {np.max(np.abs(g - ref)) / np.max(ref):13.1e}")


if __name__ == "__main__":
    lookup_table()
    conversion_table()
    section_kernel_table()
