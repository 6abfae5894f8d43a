"""Every offset and code of the common parts under one namespace, for the Python side
(``from adaptquad.kernels import names as K``: ``K.P_M``, ``K.S_J``, ``K.R_W_CMD``, ``K.ST_OK``).
A controller's own offsets are in its module (:mod:`adaptquad.kernels.controllers`)."""

from __future__ import annotations

from . import disturbance, index, layout, observer, plant, reference

for _m in (layout, plant, reference, disturbance, observer, index):
    globals().update({k: v for k, v in vars(_m).items() if k.isupper() and k[0] != "_"})
del _m
