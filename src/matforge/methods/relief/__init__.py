"""A learned relief prior for flash photos: a small U-Net that reads the relief from the shading.

In a flash photo every pixel is lit from a known direction (the renderer's geometry): head-on under
the highlight, obliquely toward the borders. A bump's shading therefore depends on where it lies,
and the same material shows its relief as a derivative along the light's direction away from the
flash and as darkened creases under it. The heuristic reads luminance as height everywhere
(dark = deep), which carries the flash into the height; this network is given the light's direction
at every pixel beside the photo, and is trained on simulated flash photos of procedural materials
and of real texture sets (colour + normal map pairs; the shipped prior: Debian's ``redeclipse-data``)
with known normals (:mod:`~.data`), so it learns the shape-from-shading the geometry implies.

Modules: :mod:`~.config` (network and training options), :mod:`~.networks` (the U-Net),
:mod:`~.data` (random materials and their photos), :mod:`~.train` (a resumable training run),
:mod:`~.model_io` (weights), :mod:`~.infer` (height of a photo). The default capture
(:mod:`matforge.methods.stationary`) starts its height from this prior.
"""
