"""The glTF 2.0 metallic-roughness BRDF (the specification's Appendix B), one definition for
the compiled kernels.

At a surface point with shading normal ``n``, unit direction to the viewer ``v`` and to a
light ``l`` (half vector ``h = normalize(l + v)``), base colour ``c`` (linear), ``metallic``
``m`` and ``roughness`` ``r`` (``alpha = r^2``, ``r`` clamped to at least
:data:`MIN_ROUGHNESS`)::

    D = alpha^2 / (pi * ((n.h)^2 (alpha^2 - 1) + 1)^2)                       GGX
    V = 0.5 / ((n.l) sqrt((n.v)^2 (1 - alpha^2) + alpha^2)
             + (n.v) sqrt((n.l)^2 (1 - alpha^2) + alpha^2))                 height-correlated Smith
    F(f0) = f0 + (1 - f0) (1 - |v.h|)^5                                     Schlick
    dielectric = (1 - F(0.04)) c / pi + F(0.04) D V
    metal = F(c) D V
    f = (1 - m) dielectric + m metal

with ``n.v`` clamped to [0, 1] and ``n.l`` > 0 (a light behind the surface adds nothing).
"""

from __future__ import annotations

import math

MIN_ROUGHNESS = 0.03     # alpha >= 9e-4: a mirror's highlight stays finite
DEFAULT_METALLIC = 0.0   # a material that says nothing (OBJ, PLY, OFF, an untextured mesh)
DEFAULT_ROUGHNESS = 0.5


def lit_radiance(cr, cg, cb, metallic, roughness, nx, ny, nz, vx, vy, vz, lights):  # pragma: no cover - compiled
    """Linear ``(r, g, b)`` outgoing radiance toward unit ``v`` of a point with unit shading
    normal ``n``, base colour ``c``, ``metallic`` and ``roughness``, under ``lights`` (L, 6)
    (:func:`pipeline.geometry.lights.lights_array`): ``sum f(l, v) E max(n.l, 0)`` (the module
    docstring; emissive light is the caller's)."""
    r = max(roughness, MIN_ROUGHNESS)
    a = r * r
    a2 = a * a
    nv = min(max(nx * vx + ny * vy + nz * vz, 0.0), 1.0)
    sv = math.sqrt(nv * nv * (1.0 - a2) + a2)
    m = metallic
    kd = (1.0 - m) / math.pi          # the diffuse lobe's weight before Fresnel
    dn = 0.5 * a2 / math.pi           # GGX's numerator times the visibility's 1/2
    outr = outg = outb = 0.0
    for i in range(lights.shape[0]):
        lx, ly, lz = lights[i, 0], lights[i, 1], lights[i, 2]
        nl = nx * lx + ny * ly + nz * lz
        if nl <= 0.0:
            continue
        nl = min(nl, 1.0)
        hx, hy, hz = lx + vx, ly + vy, lz + vz
        hn = math.sqrt(hx * hx + hy * hy + hz * hz)
        inv = 1.0 / hn if hn > 0.0 else 1.0
        nh = min(max((nx * hx + ny * hy + nz * hz) * inv, 0.0), 1.0)
        vh = min(abs(vx * hx + vy * hy + vz * hz) * inv, 1.0)
        k = nh * nh * (a2 - 1.0) + 1.0
        spec = dn / (k * k * (nl * sv + nv * math.sqrt(nl * nl * (1.0 - a2) + a2)))     # D V
        x = 1.0 - vh
        x2 = x * x
        s5 = x2 * x2 * x
        fd = 0.04 + 0.96 * s5
        # f = (1 - m) ((1 - F(0.04)) c / pi + F(0.04) D V) + m F(c) D V, as  c * kc + k0
        kc = kd * (1.0 - fd) + m * spec * (1.0 - s5)
        k0 = ((1.0 - m) * fd + m * s5) * spec
        outr += (cr * kc + k0) * lights[i, 3] * nl
        outg += (cg * kc + k0) * lights[i, 4] * nl
        outb += (cb * kc + k0) * lights[i, 5] * nl
    return outr, outg, outb
