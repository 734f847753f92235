"""Certification of IRIS-ZO's regions by samples: shrunk or cut until clean.

IRIS-ZO's regions (`cmd_drake.navigation.regions`) are probabilistically
collision-free (its test of ``epsilon`` at confidence ``1 - delta``).  Each
region is then sampled uniformly (hit-and-run, seeded) and made smaller until
``settings.certify_samples`` samples of it (``settings`` a
`cmd_drake.navigation.regions.RegionSettings`) are all collision-free on the
checker (`cmd_drake.navigation.regions.make_checker`): shrunk about its seed
(`certify`, the whole-map decomposition's), or cut by separating hyperplanes
at the colliding samples (`certify_by_cuts`, a query's, which keeps the poses
a region was grown to contain).
"""

from __future__ import annotations

import numpy as np

__all__ = ["certify", "certify_by_cuts"]

def certify(region, seed_point, checker, settings, index: int):
    """``region`` shrunk about ``seed_point`` until ``settings.certify_samples``
    uniform samples of it are all collision-free, or None.

    The samples are hit-and-run (``HPolyhedron.UniformSample``, 5 mixing
    steps) from ``RandomGenerator(settings.seed + index)``; one shrinking step
    maps the region to ``{c + s (q - c)}`` (``s = settings.shrink``, ``c`` the
    seed), ``A q <= s b + (1 - s) A c``, so the seed stays inside.  At most 30
    steps (the region then has 0.04 of its size along each axis); a region
    still not clean is dropped (None).  With 0 of N = 200 samples in
    collision, the fraction of the region in collision is below
    ``3 / N = 1.5 %`` at 95 % confidence (the rule of three), on top of
    IRIS-ZO's own test of ``epsilon = 1 %``.
    """
    from pydrake.common import RandomGenerator
    from pydrake.geometry.optimization import HPolyhedron
    n = int(settings.certify_samples)
    if n <= 0:
        return region
    c = np.asarray(seed_point, dtype=float)
    A, b = region.A(), region.b()
    for _ in range(31):
        r = HPolyhedron(A, b)
        gen = RandomGenerator(int(settings.seed) + int(index))
        x = c if r.PointInSet(c, 1e-9) else r.ChebyshevCenter()
        samples = np.empty((n, c.size))
        for k in range(n):
            x = r.UniformSample(gen, x, 5)
            samples[k] = x
        if all(checker.CheckConfigsCollisionFree(samples)):
            return r
        b = settings.shrink * b + (1.0 - settings.shrink) * (A @ c)
    return None


def certify_by_cuts(region, seed_point, checker, settings, index: int,
                    keep=None, steps: int = 10):
    """``region`` cut by separating hyperplanes until ``settings.certify_samples``
    uniform samples of it are all collision-free, or None.

    The samples are drawn as in `certify`.  Each colliding sample ``s`` still
    in the region (nearest to the seed first) is cut away by a half-space
    whose normal points from the seed ``c`` to ``s`` and whose plane passes
    through the last collision-free point of the segment from ``c`` to ``s``
    (``steps`` bisections): IRIS-ZO's own counterexample step, with the
    collision boundary found along the ray from the seed.  A plane is moved
    out (toward ``s``) to keep the poses of ``keep`` (rows) inside when that
    still excludes ``s``.  The region only loses what lies beyond the
    colliding samples, not a fraction of its size along every axis as
    `certify`'s shrinking does, so the poses it was grown to contain (a
    door's headings) stay in it.  At most 30 rounds of samples; a region
    still not clean is dropped (None).
    """
    from pydrake.common import RandomGenerator
    from pydrake.geometry.optimization import HPolyhedron
    n = int(settings.certify_samples)
    if n <= 0:
        return region
    c = np.asarray(seed_point, dtype=float)
    if not checker.CheckConfigCollisionFree(c):
        return None
    keep = np.zeros((0, c.size)) if keep is None else np.atleast_2d(np.asarray(keep, float))
    A, b = np.asarray(region.A()), np.asarray(region.b())
    gen = RandomGenerator(int(settings.seed) + int(index))
    for _ in range(30):
        r = HPolyhedron(A, b)
        x = c if r.PointInSet(c, 1e-9) else r.ChebyshevCenter()
        samples = np.empty((n, c.size))
        for k in range(n):
            x = r.UniformSample(gen, x, 5)
            samples[k] = x
        bad = samples[~np.asarray(checker.CheckConfigsCollisionFree(samples), dtype=bool)]
        if not len(bad):
            return r
        for s in bad[np.argsort(np.linalg.norm(bad - c, axis=1))]:
            if np.any(A @ s > b):   # already cut away
                continue
            lo, hi = 0.0, 1.0
            for _ in range(int(steps)):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if checker.CheckConfigCollisionFree(c + mid * (s - c)) \
                    else (lo, mid)
            normal = (s - c) / max(np.linalg.norm(s - c), 1e-12)
            off = float(normal @ (c + lo * (s - c)))
            if len(keep):
                off = max(off, min(float(np.max(keep @ normal)) + 1e-6,
                                   float(normal @ s) - 1e-6))
            A, b = np.vstack([A, normal]), np.r_[b, off]
    return None
