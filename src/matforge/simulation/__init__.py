"""Simulation above the renderer: flash photos of known maps (:mod:`.photo`), for examples, tests and benchmarks.

(Procedural maps themselves need no renderer and live in :mod:`matforge.materials.procedural`; scans of the
flatbed method are simulated in :mod:`matforge.methods.flatbed.scanners`.)
"""
