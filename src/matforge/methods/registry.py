"""The registered methods: every way matforge recovers maps, behind one interface.

A :class:`Method` has a name, the input it takes (a flash ``photo`` or a flatbed ``scan``), the paper
it implements, its config class and ``recover``:

- photo methods: ``recover(linear_photo (1, 3, H, W), settings=RenderSettings, config=None) -> MaterialMaps``,
  photo-sized maps (the GAN's 2x maps are its own synthesis; see the README's sizes section);
- scan methods: ``recover(scan (1, 3, H, W) encoded, config=None, backlit=None) -> MaterialMaps`` (thin
  layer: opacity and transmittance too); ``config`` is the model file (None: the shipped model, or with a
  ``backlit`` scan the one shipped for back-lit scans).

Each method package keeps the same module names where it has the part: ``config``, ``networks``,
``train``, ``infer``, ``model_io`` (``egsr2020``, ``flatbed``); the learning-free methods are single
modules (``heuristic``, ``stationary``). The command line (``matforge methods``), the capture pipeline
and ``matforge bench`` look methods up here (:func:`get`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from matforge.errors import UserError
from matforge.materials.maps import MaterialMaps

#: What a method takes.
SOURCES = ("photo", "scan")


@dataclass(frozen=True)
class Method:
    """One registered method (module docstring)."""

    name: str
    source: str
    paper: str
    summary: str
    config_class: type | None
    recover: Callable[..., MaterialMaps]
    package: str


def _heuristic(photo, *, settings, config=None) -> MaterialMaps:
    from matforge.methods.heuristic import heuristic_maps

    return heuristic_maps(photo, settings=settings, relief=1.0 if config is None else float(config))


def _stationary(photo, *, settings, config=None, progress=None, history=None) -> MaterialMaps:
    from matforge.methods.stationary import StationaryConfig, stationary_maps

    return stationary_maps(photo, settings=settings, config=config if config is not None else StationaryConfig(),
                           progress=progress, history=history)


def _gan(photo, *, settings, config=None) -> MaterialMaps:
    """The per-photo GAN trained in memory (``config``: an EGSR 2020 TrainConfig, default the ``fast`` preset),
    then its 2x synthesis of the photo."""
    from matforge.methods.egsr2020.config import PRESETS
    from matforge.methods.egsr2020.infer import synthesize
    from matforge.methods.egsr2020.train import train

    cfg = config if config is not None else PRESETS["fast"]
    # a flash photo: the config's renderer at the photo's field of view; another light (a scanner's lamp):
    # the render-and-discriminate loop is trained under that light itself
    own = settings if settings.light == "directional" else None
    if own is None:
        cfg = cfg.replace(fov_deg=settings.fov_deg)
    run = train(photo, cfg, progress=False, settings=own)
    return synthesize(run.generator, photo, settings=own or cfg.render_settings(), base=run.base)


def _flatbed(scan, *, config=None, backlit=None) -> MaterialMaps:
    from matforge.methods.flatbed.infer import estimate
    from matforge.methods.flatbed.model_io import load_model

    return estimate(load_model(config, backlit=backlit is not None), scan, backlit=backlit)[0]


def _config_classes() -> dict[str, type | None]:
    from matforge.methods.egsr2020.config import TrainConfig as GanConfig
    from matforge.methods.flatbed.config import TrainConfig as FlatbedConfig
    from matforge.methods.stationary import StationaryConfig

    return {"stationary": StationaryConfig, "gan": GanConfig, "flatbed": FlatbedConfig}


def methods() -> dict[str, Method]:
    """Every registered method by name."""
    cls = _config_classes()
    return {m.name: m for m in (
        Method("stationary", "photo", "matforge", "inverse rendering under a stationarity prior (the default capture)",
               cls["stationary"], _stationary, "matforge.methods.stationary"),
        Method("heuristic", "photo", "matforge", "learning-free single-photo estimate: the base and baseline",
               None, _heuristic, "matforge.methods.heuristic"),
        Method("gan", "photo", "EGSR 2020", "per-photo unsupervised GAN, joint recovery and 2x synthesis",
               cls["gan"], _gan, "matforge.methods.egsr2020"),
        Method("flatbed", "scan", "flatbed 2025", "delighting CycleGAN + SVBSDF estimator (opacity, transmittance)",
               cls["flatbed"], _flatbed, "matforge.methods.flatbed"),
    )}


def get(name: str, source: str | None = None) -> Method:
    """The method ``name`` (taking ``source``, when given); :class:`UserError` naming the choices otherwise."""
    table = methods()
    if name not in table or (source is not None and table[name].source != source):
        names = [n for n, m in table.items() if source is None or m.source == source]
        kind = f" for a {source}" if source else ""
        raise UserError(f"unknown method {name!r}{kind}; use one of {', '.join(names)}")
    return table[name]
