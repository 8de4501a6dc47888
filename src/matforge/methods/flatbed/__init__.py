"""The flatbed-scanner SVBSDF estimator (flatbed 2025: Rodriguez-Pardo et al., "Single-image Reflectance and
Transmittance Estimation from Any Flatbed Scanner", 2025, supplementary material).

Modules, in reading order: :mod:`.config` (presets), :mod:`.blocks` (network pieces),
:mod:`.generators` (delighting/relighting U-Nets and their CycleGAN), :mod:`.estimator` (the SVBSDF
estimator, elliptical-grid normals), :mod:`.discriminator` (U-Net discriminator, CutMix losses),
:mod:`.losses`, :mod:`.augment`, :mod:`.scanners` (simulated scans), :mod:`.families` (lace, paper,
plastic), :mod:`.data` (shards on disk, the data set), :mod:`.ddp`, :mod:`.train`, :mod:`.infer`
(the model and the estimate). The ``matforge scan`` command is :func:`matforge.pipeline.scan_command`;
the evaluation is :mod:`matforge.eval.flatbed`.
"""
