"""Training data: A* positives, penetrating negatives, per-epoch noise, projection, H-supervision points.

Everything is drawn from one ``numpy.random.Generator``, so a seed gives the same data.
"""
from __future__ import annotations

import heapq
import math

import numpy as np

from ..world.geometry import polyline_clearance, polyline_length, resample_polyline, segments_clearance
from ..world.scene import Scene
from .train_config import TrainConfig

# ---------------------------------------------------------------------------- data: A* positives
def grown(discs: np.ndarray, cfg: TrainConfig, margin: float) -> np.ndarray:
    """Discs grown by ``margin`` (negative: shrunk), in metres or, with ``cfg.relative``, in units of each radius."""
    d = np.array(discs, dtype=float).reshape(-1, 3)
    d[:, 2] = d[:, 2] * (1.0 + margin) if cfg.relative else d[:, 2] + margin
    return d


def _grid_edges(scene: Scene, n: int, margin: float):
    """Lattice nodes and 16-neighbour edges whose segment keeps ``margin`` from every disc."""
    xmin, xmax, ymin, ymax = scene.bounds
    xs, ys = np.linspace(xmin, xmax, n), np.linspace(ymin, ymax, n)
    gx, gy = np.meshgrid(xs, ys, indexing="xy")
    nodes = np.stack([gx.ravel(), gy.ravel()], -1)
    offs = [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1),
            (1, 2), (2, 1), (-1, 2), (-2, 1), (1, -2), (2, -1), (-1, -2), (-2, -1)]
    ii, jj = np.divmod(np.arange(n * n), n)
    src, dst = [], []
    for dj, di in offs:
        ti, tj = ii + di, jj + dj
        ok = (ti >= 0) & (ti < n) & (tj >= 0) & (tj < n)
        src.append(np.flatnonzero(ok))
        dst.append((ti * n + tj)[ok])
    src, dst = np.concatenate(src), np.concatenate(dst)
    free = segments_clearance(nodes[src], nodes[dst], scene.obstacles) > margin
    return nodes, src[free], dst[free]


def _astar(nodes, adj, weight, s: int, t: int) -> list[int] | None:
    """A* with the Euclidean heuristic (admissible: every edge costs >= its length)."""
    goal = nodes[t]
    h = lambda k: math.hypot(nodes[k, 0] - goal[0], nodes[k, 1] - goal[1])
    best = {s: 0.0}
    prev = {s: -1}
    heap = [(h(s), 0.0, s)]
    closed = set()
    while heap:
        _, g, k = heapq.heappop(heap)
        if k in closed:
            continue
        if k == t:
            out = [k]
            while prev[out[-1]] >= 0:
                out.append(prev[out[-1]])
            return out[::-1]
        closed.add(k)
        for m, w in zip(*adj[k]):
            ng = g + w * weight(k, m)
            if ng < best.get(m, math.inf):
                best[m] = ng
                prev[m] = k
                heapq.heappush(heap, (ng + h(m), ng, m))
    return None


def _nearest_free_node(nodes, src, p) -> int:
    has_edge = np.zeros(len(nodes), bool)
    has_edge[src] = True
    cand = np.flatnonzero(has_edge)
    return int(cand[np.argmin(np.hypot(*(nodes[cand] - p).T))])


def positive_paths(scene: Scene, rng: np.random.Generator, cfg: TrainConfig) -> np.ndarray:
    """``cfg.n_pos`` collision-free start-goal paths (n_pos, waypoints, 2) from A* with diversity.

    Diversity: every path is the A* optimum under its own randomly perturbed cost field
    (multiplicative Gaussian bumps); every second path is routed through a random free via-point.
    Paths are resampled to ``waypoints`` points by arc length and must keep clearance
    > pos_margin (or > 0 when the margin is 0) and be at most pos_max_ratio x the shortest one.
    """
    nodes, src, dst = _grid_edges(scene.with_(obstacles=grown(scene.obstacles, cfg, cfg.pos_margin)),
                                  cfg.astar_grid, 0.0)
    order = np.argsort(src, kind="stable")
    src, dst = src[order], dst[order]
    w = np.hypot(*(nodes[dst] - nodes[src]).T)
    bounds = np.searchsorted(src, np.arange(len(nodes) + 1))
    adj = [(dst[bounds[k]:bounds[k + 1]], w[bounds[k]:bounds[k + 1]]) for k in range(len(nodes))]
    s = _nearest_free_node(nodes, src, scene.start)
    t = _nearest_free_node(nodes, src, scene.goal)
    shortest = _astar(nodes, adj, lambda a, b: 1.0, s, t)
    base_len = polyline_length(np.vstack([scene.start, nodes[shortest], scene.goal]))
    xmin, xmax, ymin, ymax = scene.bounds
    via_clear = grown(scene.obstacles, cfg, max(cfg.pos_margin, 0.0))
    path_clear = grown(scene.obstacles, cfg, max(0.5 * cfg.pos_margin, 0.0))
    out, tries = [], 0
    while len(out) < cfg.n_pos:
        tries += 1
        if tries > 50 * cfg.n_pos:
            raise RuntimeError(f"could only sample {len(out)} of {cfg.n_pos} positive paths")
        nb = int(rng.integers(2, 7))
        centres = rng.uniform([xmin, ymin], [xmax, ymax], (nb, 2))
        amps = rng.uniform(0.5, 3.0, nb)
        widths = rng.uniform(0.2, 0.6, nb)

        def field_at(p):
            d2 = ((p[None] - centres) ** 2).sum(-1)
            return 1.0 + float(np.sum(amps * np.exp(-d2 / (2 * widths ** 2))))

        cache = {}

        def weight(a, b):
            for k in (a, b):
                if k not in cache:
                    cache[k] = field_at(nodes[k])
            return 0.5 * (cache[a] + cache[b])

        if len(out) % 2 == 1:  # via-point
            while True:
                v = rng.uniform([-1.2, -1.2], [1.2, 1.2])
                if segments_clearance(v[None], v[None], via_clear)[0] > 0.05:
                    break
            vnode = _nearest_free_node(nodes, src, v)
            a = _astar(nodes, adj, weight, s, vnode)
            b = _astar(nodes, adj, weight, vnode, t)
            chain = None if a is None or b is None else a + b[1:]
        else:
            chain = _astar(nodes, adj, weight, s, t)
        if chain is None:
            continue
        poly = np.vstack([scene.start, nodes[chain], scene.goal])
        if polyline_length(poly) > cfg.pos_max_ratio * base_len:
            continue
        path = resample_polyline(poly, cfg.waypoints)
        if polyline_clearance(path, path_clear) <= 0.0:
            continue
        if any(np.mean(np.hypot(*(path - q).T)) < 0.01 for q in out):
            continue  # a duplicate of an earlier path
        out.append(path)
    return np.stack(out)


def negative_paths(scene: Scene, rng: np.random.Generator, cfg: TrainConfig) -> np.ndarray:
    """``cfg.n_neg`` start-goal paths that penetrate a disc (random search over via-points).

    Each candidate is a polyline start -> 1..3 random via-points -> goal (a via-point is drawn
    inside a random disc with probability 1/2, else uniformly in [-1.2, 1.2]^2), resampled to
    ``waypoints``; kept when it penetrates a disc deeper than neg_min_depth.
    """
    out = []
    obs = scene.obstacles
    deep = grown(obs, cfg, -cfg.neg_min_depth)
    tries = 0
    while len(out) < cfg.n_neg:
        tries += 1
        if tries > 200 * cfg.n_neg:
            raise RuntimeError(f"could only sample {len(out)} of {cfg.n_neg} negative paths")
        k = int(rng.integers(1, 4))
        vias = []
        for _ in range(k):
            if len(obs) and rng.random() < 0.5:
                x, y, r = obs[int(rng.integers(len(obs)))]
                rho, ang = r * math.sqrt(rng.random()), rng.uniform(0, 2 * math.pi)
                vias.append([x + rho * math.cos(ang), y + rho * math.sin(ang)])
            else:
                vias.append(rng.uniform(-1.2, 1.2, 2).tolist())
        poly = np.vstack([scene.start, np.array(vias), scene.goal])
        path = resample_polyline(poly, cfg.waypoints)
        if polyline_clearance(path, deep) < 0.0:
            out.append(path)
    return np.stack(out)


# ---------------------------------------------------------------------------- noise
def perturb(paths: np.ndarray, rng: np.random.Generator, cfg: TrainConfig) -> np.ndarray:
    """Additive noise on the interior waypoints (endpoints fixed), redrawn at every call."""
    b, n, _ = paths.shape
    if cfg.noise <= 0:
        return paths.copy()
    if cfg.noise_kind == "white":
        d = rng.normal(0.0, cfg.noise, (b, n, 2))
    elif cfg.noise_kind == "smooth":
        t = np.linspace(0.0, 1.0, n)
        k = np.arange(1, cfg.noise_modes + 1)
        basis = np.sin(np.pi * k[:, None] * t[None])                 # (K, n), zero at the ends
        w = 1.0 / k
        w = w * math.sqrt(2.0 / np.sum(w * w))                        # RMS displacement = noise
        coef = rng.normal(0.0, cfg.noise, (b, len(k), 2)) * w[None, :, None]
        d = np.einsum("bkc,kn->bnc", coef, basis)
    else:
        raise ValueError(f"noise_kind must be 'white' or 'smooth', got {cfg.noise_kind!r}")
    d[:, 0] = 0.0
    d[:, -1] = 0.0
    return paths + d


def project_out(paths: np.ndarray, discs: np.ndarray, margin: float, relative: bool = False) -> np.ndarray:
    """Move waypoints that lie within ``margin`` of a rim (or inside) radially to r + margin (r (1 + margin)
    when ``relative``)."""
    p = paths.copy()
    for x, y, r in discs:
        v = p - np.array([x, y])
        rho = np.hypot(v[..., 0], v[..., 1])
        out = r * (1.0 + margin) if relative else r + margin
        bad = rho < out
        if np.any(bad):
            scale = out / np.maximum(rho[bad], 1e-9)
            p[bad] = np.array([x, y]) + v[bad] * scale[:, None]
    return p


# ---------------------------------------------------------------------------- supervision points
def supervision_points(scene: Scene, rng: np.random.Generator, cfg: TrainConfig):
    """Points for the direct H supervision: (pts (P,2), normal (P,2), kind (P,) int).

    kind 0: inside a disc with rho <= inner_frac r; 1: rim band [inner_frac r, r];
    2: free space (beyond r + free_margin of every disc), half in annuli round the discs,
    half uniform in the bounds.
    """
    obs = scene.obstacles
    n = cfg.n_sup
    pts, nrm, kind = [], [], []
    if len(obs):
        per = max(1, n // (4 * len(obs)))
        for x, y, r in obs:
            for k, (lo, hi) in enumerate([(0.0, cfg.inner_frac * r), (cfg.inner_frac * r, r)]):
                rho = np.sqrt(rng.uniform(lo * lo, hi * hi, per))
                ang = rng.uniform(0, 2 * math.pi, per)
                u = np.stack([np.cos(ang), np.sin(ang)], -1)
                pts.append(np.array([x, y]) + rho[:, None] * u)
                nrm.append(u)
                kind.append(np.full(per, k))
            unit = r if cfg.relative else 1.0
            rho = rng.uniform(r + cfg.free_margin * unit, r + (cfg.free_margin + cfg.free_band) * unit, per)
            ang = rng.uniform(0, 2 * math.pi, per)
            u = np.stack([np.cos(ang), np.sin(ang)], -1)
            pts.append(np.array([x, y]) + rho[:, None] * u)
            nrm.append(u)
            kind.append(np.full(per, 2))
    xmin, xmax, ymin, ymax = scene.bounds
    q = rng.uniform([xmin, ymin], [xmax, ymax], (n // 4 if len(obs) else n, 2))
    pts.append(q)
    nrm.append(np.tile([1.0, 0.0], (len(q), 1)))
    kind.append(np.full(len(q), 2))
    pts, nrm, kind = np.concatenate(pts), np.concatenate(nrm), np.concatenate(kind)
    if len(obs):
        # free points keep free_margin from every rim (in units of that disc's radius when relative)
        dist = np.min(np.hypot(pts[:, None, 0] - obs[None, :, 0], pts[:, None, 1] - obs[None, :, 1])
                      - grown(obs, cfg, cfg.free_margin)[None, :, 2], 1)
        keep = (kind != 2) | (dist >= 0.0)
        # rim/inner points that fall inside another disc keep their own disc's normal (harmless)
        pts, nrm, kind = pts[keep], nrm[keep], kind[keep]
    return pts, nrm, kind


# ---------------------------------------------------------------------------- the training distribution
POOL_BOUNDS = (-1.5, 1.5, -1.5, 1.5)


def _random_discs(rng: np.random.Generator, cfg: TrainConfig) -> np.ndarray:
    """0-8 discs with log-uniform radii, centres uniform in [-1.2, 1.2]^2; with probability pool_clusters,
    one of them replaced by a chain of 3-8 overlapping discs along a random line (a wall)."""
    k = int(rng.integers(cfg.pool_discs[0], cfg.pool_discs[1] + 1))
    lo, hi = (math.log(v) for v in cfg.pool_radius)
    discs = [[*rng.uniform(-1.2, 1.2, 2), math.exp(rng.uniform(lo, hi))] for _ in range(k)]
    if k and rng.random() < cfg.pool_clusters:
        discs.pop()
        m = int(rng.integers(3, 9))
        r = math.exp(rng.uniform(lo, min(hi, math.log(0.3))))
        c0, ang = rng.uniform(-1.0, 1.0, 2), rng.uniform(0, 2 * math.pi)
        step = r * rng.uniform(0.6, 1.6)                  # rim-to-rim overlap or a small gap
        discs += [[*(c0 + i * step * np.array([math.cos(ang), math.sin(ang)])), r] for i in range(m)]
    return np.array(discs, dtype=float).reshape(-1, 3).round(4)


def training_pool(cfg: TrainConfig, rng: np.random.Generator) -> list[Scene]:
    """The paper's training scene, then ``cfg.pool`` random scenes on its 3 x 3 map: random discs
    (``_random_discs``), a start and a goal anywhere at least 0.8 apart and 0.05 from every rim; only
    scenes with a collision-free path (exact) are kept."""
    from ..world.exact import shortest_path
    from ..world.scene import default_scene
    scenes = [default_scene()]
    while len(scenes) < cfg.pool + 1:
        discs = _random_discs(rng, cfg)
        s, g = rng.uniform(-1.4, 1.4, 2).round(4), rng.uniform(-1.4, 1.4, 2).round(4)
        if math.dist(s, g) < 0.8 or any(segments_clearance(p[None], p[None], discs)[0] < 0.05 for p in (s, g)):
            continue
        if not math.isfinite(shortest_path(s, g, discs, POOL_BOUNDS)[0]):
            continue
        scenes.append(Scene(name=f"pool_{len(scenes):03d}", bounds=POOL_BOUNDS, start=s, goal=g, obstacles=discs))
    return scenes
