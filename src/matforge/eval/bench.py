"""``matforge bench``: run material-capture methods over an evaluation suite and score them.

Every method (:data:`METHODS`) runs on every case of a suite (:mod:`matforge.eval.suites`); each
result is scored with :mod:`matforge.eval.metrics` and the whole run is written by
:mod:`matforge.eval.report` (``results.json``, ``report.md``, figures).

Methods
-------
- ``flat``, ``heuristic``: the baselines of :mod:`matforge.eval.baselines`, pixel-aligned (1x).
- ``stationary``: the default capture's maps (:mod:`matforge.methods.stationary`), 1x;
  ``stationary-base``: its base alone (iteration 0: the heuristic's diffuse, specular and roughness,
  the learned relief prior's height plus half the heuristic's), so that what the
  optimisation adds is in the same table; ``stationary-tileable``: ``stationary`` made seamless
  (:func:`matforge.sizing.make_tileable`), to measure what tiling costs.
- ``brute-force``: the heuristic at 1x, then each map quilted separately to 2x (paper Sec. 4.2,
  Fig. 12); not pixel-aligned, so it gets the synthesis metrics only.
- ``joint-quilt``: its control, the heuristic at 1x quilted to 2x with all maps stacked (one set of
  block choices); the two differ only in whether the maps are synthesised together.
- ``fast``, ``paper``: the per-photo GAN (EGSR 2020) with that preset of
  :mod:`matforge.methods.egsr2020.config`, 2x maps.
- The paper's Sec. 4.3 ablations, each the ``fast`` preset with one change so that they run on a
  CPU: ``ablation-trained-encoder`` (the encoder is optimised too), ``ablation-one-stream`` (one
  decoder for all six channels), ``ablation-adv-render`` (L_adv + L_render, eq. 11, instead of
  L_adv + L_d) and ``ablation-adv-only`` (L_adv alone).
- ``pixel-aligned``: the ``fast`` preset with the paper's Sec. 4.2 pixel-aligned generator (1x maps),
  the variant the paper uses for its pixel-aligned comparison (Fig. 9).

Budgets
-------
A learned method trains until its wall-clock budget (seconds per capture, from the start of
:func:`~matforge.methods.egsr2020.train.train`, the guessed-diffuse set-up included) runs out, or
until its preset's iteration count, whichever comes first; then it synthesises maps from the whole
photo. With several budgets (``60,120``) one training run per capture serves them all: when the
clock passes a budget the current generator's maps are taken (the time taken to synthesise them is
not counted against later budgets). Wall-clock budgets buy fewer iterations on a busy machine:
``iterations`` is recorded with every result. A photo smaller than twice a preset's candidate tile
(paper Sec. 3.1) trains on the largest tile that fits; the tile used is recorded.

How 2x results meet the ground truth
------------------------------------
The generator is trained to turn the centre x_c of a candidate tile x into maps whose render looks
like the whole of x (paper Sec. 3.3): once trained, its output keeps the photo's pixel scale and
covers twice its extent, the photo's own pixels in the centre. Early in training (the budgets a CPU
affords) it does something else: its output follows the input's layout enlarged 2x, the starting
point of its nearest-neighbour decoder. Pixel-aligned metrics (map errors, novel-light renders) are
taken on whichever of the two photo-sized readings, the centre ``H x W`` crop or the 2x area-average
(normals renormalised), correlates better with the photo's guessed diffuse map (eq. 7): a choice made
from the photo alone (:func:`register_2x`, recorded as ``aligned_by``). Whether the result then
lines up with the truth is measured, not assumed: ``diffuse_ncc`` is the normalised cross-correlation
of the scored diffuse luminance with the truth's (≈ 1 aligned, ≈ 0 for maps that only resemble the
photo). The synthesis metrics (VGG SWD and Gram distances, ``truth_consistency``, seams) compare the
whole 2x result with the 1x truth.

Synthesis consistency
---------------------
``synthesis_consistency`` (:func:`~matforge.eval.metrics.cross_map_consistency` against the maps a
result was synthesised from, its source) isolates synthesis from recovery: whether enlarging kept
the dependence between the maps that the method's own 1x maps have. The source of ``brute-force``
and ``joint-quilt`` is the heuristic's 1x maps they quilt. The GAN has no separate 1x recovery; its
source is its own photo-sized reading (:func:`register_2x`), the part of its output that stands for
the photo. Read by centre crop, that centre is left out of the scored result (the consistency's
``mask``), so only the synthesised surround is scored, as quilting's whole output is. Read by area
average (a generator early in training, whose output is the photo's layout enlarged), the source is
the output itself at half scale: the score is then close to 1 by construction and can only show
that the enlargement did not pull the maps apart. Either way it cannot tell whether the GAN's own dependence between
maps is right; ``truth_consistency`` can, mixed with recovery errors. 1x methods synthesise nothing
and get ``None``.

The GAN knows nothing of the camera's exposure: its albedos are in the photo's units, off the
truth's by the factor 2^e of the simulated photo's exposure e
(:func:`matforge.simulation.photo.auto_exposure`). Its diffuse and specular maps are divided by
that factor before scoring (the render is linear in both, but for the Fresnel term, which is F0
itself only at normal incidence), which is the knowledge the baselines get through their render
settings.

Metrics per result: :func:`~matforge.eval.metrics.map_errors`, ``diffuse_ncc``,
:func:`~matforge.eval.metrics.render_errors` (RMSE in sRGB, SSIM, LPIPS; LPIPS only when the
weights of ``matforge weights fetch`` are present, else ``None``) and
the quantities of :func:`~matforge.eval.metrics.synthesis_metrics` (SWD and Gram ``None`` without
the VGG weights), computed by :class:`Scorer`, which extracts the truth's VGG features once per case.
Cases without ground truth (the ``photos`` suite) get the seam scores and the synthesis consistency
only. A method that fails on a case is recorded with its error and the run goes on.
"""

from __future__ import annotations

import dataclasses
import math
import os
import platform
import re
import subprocess
import time
import traceback
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Iterable

import torch
import torch.nn.functional as F

from matforge.errors import UserError
from matforge.eval import baselines
from matforge.eval.metrics import (cross_map_consistency, gram_features, imprint_scores, imprint_vs_truth, map_errors,
                                   render_errors, seam_scores, swd_features, synthesis_renders, vgg_features)
from matforge.eval.suites import SUITES, STK_SETS, Case, load_suite
from matforge.perceptual.weights import FETCH_HINT, weight_path
from matforge.materials.maps import MaterialMaps, luminance
from matforge.methods.egsr2020.config import PRESETS, TrainConfig
from matforge.imaging import guessed_diffuse

FAST = PRESETS["fast"]


@dataclass(frozen=True)
class Method:
    """A method the benchmark can run.

    Attributes:
        name: its name on the command line.
        description: one line for the report.
        recover: for learning-free methods, ``recover(case) -> MaterialMaps``.
        synthesise: for learning-free synthesis baselines, what enlarges the recovered maps
            (``synthesise(maps) -> MaterialMaps``); the recovered maps are the result's source.
        config: for the GAN, its training options.
        aligned: whether the result (for 2x GAN maps, a photo-sized reading of it) lies on the photo's
            pixel grid.
    """

    name: str
    description: str
    recover: Callable[[Case], MaterialMaps] | None = None
    synthesise: Callable[[MaterialMaps], MaterialMaps] | None = None
    config: TrainConfig | None = None
    aligned: bool = True

    @property
    def learned(self) -> bool:
        return self.config is not None


def _flat(case: Case) -> MaterialMaps:
    return baselines.flat(case.photo, settings=case.settings)


def _heuristic(case: Case) -> MaterialMaps:
    return baselines.heuristic(case.photo, settings=case.settings)


def _stationary(case: Case) -> MaterialMaps:
    from matforge.methods.stationary import stationary_maps

    return stationary_maps(case.photo, settings=case.settings)


def _stationary_base(case: Case) -> MaterialMaps:
    from matforge.methods.stationary import StationaryConfig, stationary_maps

    return stationary_maps(case.photo, settings=case.settings, config=StationaryConfig(iterations=0))


def _stationary_heuristic_prior(case: Case) -> MaterialMaps:
    from matforge.methods.stationary import StationaryConfig, stationary_maps

    return stationary_maps(case.photo, settings=case.settings, config=StationaryConfig(relief_prior="heuristic"))


def _heuristic_base(case: Case) -> MaterialMaps:
    from matforge.methods.heuristic import heuristic_maps
    from matforge.methods.stationary import BASE_RELIEF

    return heuristic_maps(case.photo, settings=case.settings, relief=BASE_RELIEF)


def _tileable(maps: MaterialMaps) -> MaterialMaps:
    from matforge.sizing import make_tileable

    return make_tileable(maps)


def _quilt_separately(maps: MaterialMaps) -> MaterialMaps:
    return baselines.quilt_separately(maps, 2)


def _quilt_jointly(maps: MaterialMaps) -> MaterialMaps:
    return baselines.quilt_jointly(maps, 2)


def _fast_with(**network_changes) -> TrainConfig:
    return FAST.replace(network=dataclasses.replace(FAST.network, **network_changes))


METHODS: dict[str, Method] = {m.name: m for m in (
    Method("flat", "best constant Lambertian material (baseline)", recover=_flat),
    Method("heuristic", "learning-free single-photo estimate (baseline)", recover=_heuristic),
    Method("stationary", "inverse rendering under a stationarity prior (the default capture), 1x",
           recover=_stationary),
    Method("stationary-base", "the stationary method's base alone (iteration 0: the learned relief prior's height "
           "plus half the heuristic's, the heuristic's other maps)", recover=_stationary_base),
    Method("stationary-heuristic-prior", "stationary, started from the heuristic's height instead of the learned "
           "relief prior", recover=_stationary_heuristic_prior),
    Method("heuristic-base", "the heuristic at half relief (the heuristic prior's base)", recover=_heuristic_base),
    Method("stationary-tileable", "stationary, made seamless (--tileable)", recover=_stationary,
           synthesise=_tileable, aligned=True),
    Method("brute-force", "heuristic at 1x, each map quilted separately to 2x (paper Sec. 4.2)",
           recover=_heuristic, synthesise=_quilt_separately, aligned=False),
    Method("joint-quilt", "heuristic at 1x, all maps quilted together to 2x (brute force's control)",
           recover=_heuristic, synthesise=_quilt_jointly, aligned=False),
    Method("fast", "per-photo GAN, CPU preset 'fast'", config=FAST),
    Method("paper", "per-photo GAN, preset 'paper' (as published)", config=PRESETS["paper"]),
    Method("ablation-trained-encoder", "fast, encoder trained too (Sec. 4.3)", config=_fast_with(train_encoder=True)),
    Method("ablation-one-stream", "fast, one decoder for all maps (Sec. 4.3)", config=_fast_with(two_stream=False)),
    Method("ablation-adv-render", "fast, L_adv + L_render (eq. 11) (Sec. 4.3)", config=FAST.replace(loss="adv+render")),
    Method("ablation-adv-only", "fast, L_adv alone (Sec. 4.3)", config=FAST.replace(loss="adv")),
    # A base is enlarged 2x, so the 1x variant makes its maps from scratch, as the paper's does.
    Method("pixel-aligned", "fast, pixel-aligned generator, 1x maps (Sec. 4.2)",
           config=_fast_with(pixel_aligned=True, base="none")),
)}


# ---------------------------------------------------------------------------------------------
# arguments
# ---------------------------------------------------------------------------------------------
def parse_methods(methods: str | Iterable[str]) -> list[str]:
    """Comma-separated (or listed) method names, checked against :data:`METHODS`."""
    names = [m.strip() for m in (methods.split(",") if isinstance(methods, str) else methods) if m.strip()]
    if not names:
        raise UserError(f"no method given; use some of {', '.join(METHODS)}")
    unknown = [m for m in names if m not in METHODS]
    if unknown:
        raise UserError(f"unknown method(s) {', '.join(unknown)}; use some of {', '.join(METHODS)}")
    if len(set(names)) != len(names):
        raise UserError(f"method list {','.join(names)} names a method twice")
    return names


def parse_budgets(budget: str | float | Iterable[float] | None) -> list[float | None]:
    """``None`` (train the whole preset), one number of seconds or a comma-separated increasing list."""
    if budget is None:
        return [None]
    if isinstance(budget, str):
        try:
            values = [float(b) for b in budget.split(",") if b.strip()]
        except ValueError:
            raise UserError(f"--budget must be seconds, or a comma-separated list like 60,120; got {budget!r}") from None
    elif isinstance(budget, (int, float)):
        values = [float(budget)]
    else:
        values = [float(b) for b in budget]
    if not values or any(not (v > 0 and math.isfinite(v)) for v in values):
        raise UserError(f"--budget must be positive seconds, got {budget!r}")
    if sorted(set(values)) != values:
        raise UserError(f"--budget values must increase, got {budget!r}")
    return values


def load_cases(suite: str, size: int | None, limit: int | None, seed: int | None = None) -> list[Case]:
    """The first ``limit`` cases of ``suite`` at ``size`` px (the suite's own default size when ``None``);
    ``seed`` draws other procedural materials and other photo noise (the suite's default: 0)."""
    if suite not in SUITES:
        raise UserError(f"unknown suite {suite!r}; use one of {', '.join(SUITES)}")
    if limit is not None and limit < 1:
        raise UserError(f"--limit must be at least 1, got {limit}")
    if size is not None and size < 32:
        raise UserError(f"--size must be at least 32 pixels, got {size}")
    kwargs: dict = {} if size is None else {"size": size}
    if seed is not None:
        if suite == "photos":
            raise UserError("the photos suite is fixed; --seed applies to the simulated suites")
        if seed < 0:
            raise UserError(f"--seed must be non-negative, got {seed}")
        kwargs["seed"] = seed
    if suite == "procedural" and limit is not None:
        kwargs["n"] = limit
    if suite == "supertuxkart" and limit is not None:
        kwargs["sets"] = STK_SETS[:limit]
    return load_suite(suite, **kwargs)[:limit]


def fitted_config(config: TrainConfig, photo: torch.Tensor) -> TrainConfig:
    """``config`` with its candidate tile shrunk to the largest that fits the photo (side >= 2 tiles)."""
    multiple = 4 if config.network.pixel_aligned else 8
    fit = min(photo.shape[-2:]) // 2 // multiple * multiple
    return config if config.tile <= fit else config.replace(tile=fit)


# ---------------------------------------------------------------------------------------------
# running one method on one case
# ---------------------------------------------------------------------------------------------
@dataclass
class Result:
    """One method's maps for one case (one per budget for learned methods).

    Attributes:
        maps: the maps as the method returned them (2x for the GAN and brute force), calibrated.
        aligned: the pixel-aligned maps scored against the truth, or ``None``.
        seconds: wall time of the method (training time up to the budget plus the synthesis).
        info: what else the report records (iterations, tile, training status).
        source: the maps ``maps`` were synthesised from, or ``None`` when nothing was synthesised
            (module docstring, "Synthesis consistency").
        source_mask: ``(H, W)`` bool of ``maps``, false where ``maps`` holds its source itself
            (left out of the synthesis consistency), or ``None``.
    """

    maps: MaterialMaps
    aligned: MaterialMaps | None
    seconds: float
    info: dict
    source: MaterialMaps | None = None
    source_mask: torch.Tensor | None = None


def exposure_calibrated(maps: MaterialMaps, photo_settings, train_settings) -> MaterialMaps:
    """GAN maps with diffuse and specular divided by the photo's exposure factor (module docstring)."""
    k = 2.0 ** (train_settings.exposure - photo_settings.exposure)
    return MaterialMaps(diffuse=(maps.diffuse * k).clamp(0.0, 1.0), specular=(maps.specular * k).clamp(0.0, 1.0),
                        roughness=maps.roughness, normal=maps.normal, extra=dict(maps.extra))


def centre_crop_maps(maps: MaterialMaps, height: int, width: int) -> MaterialMaps:
    """The ``height x width`` centre of ``maps``: the photo's pixels in a converged 2x synthesis."""
    _, h, w = maps.shape
    return maps.crop((h - height) // 2, (w - width) // 2, height, width)


def area_downsample_maps(maps: MaterialMaps, factor: int = 2) -> MaterialMaps:
    """``maps`` area-averaged by ``factor`` (normals averaged, then renormalised by :meth:`MaterialMaps.map`)."""
    return maps.map(lambda t: F.avg_pool2d(t, factor))


def register_2x(maps: MaterialMaps, photo: torch.Tensor, config: TrainConfig) -> tuple[MaterialMaps, dict]:
    """The photo-sized maps of a 2x synthesis that line up with the photo, and how they were chosen.

    Two readings of a 2x result: the centre crop (a converged generator keeps the photo's pixel
    scale and doubles the extent) and the 2x area-average (early in training the output follows the
    input's layout enlarged 2x, the nearest-neighbour decoder's starting point). The one whose diffuse
    luminance correlates best with the photo's guessed diffuse map (eq. 7, the method's own
    pixel-aligned target) is scored; the truth is not looked at.
    """
    h, w = photo.shape[-2:]
    guess = luminance(guessed_diffuse(photo, config.guess_kernel, config.guess_sigma, border="normalized"))
    readings = {"centre-crop": centre_crop_maps(maps, h, w), "area-downsample": area_downsample_maps(maps)}
    ncc = {k: normalized_cross_correlation(luminance(m.diffuse), guess) for k, m in readings.items()}
    best = max(ncc, key=ncc.get)
    return readings[best], {"aligned_by": best, "photo_ncc": ncc}


def run_baseline(method: Method, case: Case) -> Result:
    start = time.perf_counter()
    source = method.recover(case)
    maps = method.synthesise(source) if method.synthesise is not None else source
    seconds = time.perf_counter() - start
    return Result(maps, maps if method.aligned else None, seconds, {},
                  source=source if method.synthesise is not None else None)


def run_gan(method: Method, case: Case, budgets: list[float | None], device: str,
            tick: Callable[[float, int], None] = lambda seconds, iteration: None) -> list[Result]:
    """Train the GAN once on ``case``'s photo and return the maps at each budget (see the module docstring).

    ``tick(training_seconds, iteration)`` is called after every iteration (for a progress bar).
    """
    from matforge.methods.egsr2020.infer import synthesize
    from matforge.methods.egsr2020.train import train

    config = fitted_config(method.config, case.photo)
    photo = case.photo
    start = time.perf_counter()
    paused = 0.0
    snapshots: list[tuple[MaterialMaps, float, float, int]] = []  # maps, training s, synthesis s, iteration

    def take(generator, seconds: float, iteration: int) -> None:
        nonlocal paused
        t = time.perf_counter()
        maps = synthesize(generator, photo, settings=config.render_settings())
        synth = time.perf_counter() - t
        snapshots.append((maps, seconds, synth, iteration))
        paused += synth

    def callback(iteration: int, trainer) -> bool:
        seconds = time.perf_counter() - start - paused
        tick(seconds, iteration)
        while len(snapshots) < len(budgets) and budgets[len(snapshots)] is not None \
                and seconds >= budgets[len(snapshots)]:
            take(trainer.generator, seconds, iteration)
        return len(snapshots) == len(budgets)

    run = train(photo, config, progress=False, device=device, callback=callback)
    if len(snapshots) < len(budgets):
        # The preset's iterations ended before the remaining budgets: they all get the final maps.
        take(run.generator, time.perf_counter() - start - paused, run.iteration)
    return [gan_result(*snapshots[min(k, len(snapshots) - 1)], case, config) for k in range(len(budgets))]


def gan_result(maps: MaterialMaps, train_seconds: float, synth_seconds: float, iteration: int, case: Case,
               config: TrainConfig) -> Result:
    """GAN maps as scored: exposure-calibrated, with the photo-sized maps of :func:`register_2x`
    (or the maps themselves, pixel-aligned variant) as the aligned ones (module docstring)."""
    maps = exposure_calibrated(maps, case.settings, config.render_settings())
    info = {"iterations": iteration, "preset_iterations": config.iterations, "tile": config.tile,
            "stopped_by": "budget" if iteration < config.iterations else "iterations",
            "train_seconds": train_seconds, "synthesis_seconds": synth_seconds}
    if config.network.pixel_aligned:
        return Result(maps, maps, train_seconds + synth_seconds, info)
    aligned, how = register_2x(maps, case.photo, config)
    mask = None
    if how["aligned_by"] == "centre-crop":
        (_, big_h, big_w), (_, h, w) = maps.shape, aligned.shape
        mask = torch.ones(big_h, big_w, dtype=torch.bool)
        top, left = (big_h - h) // 2, (big_w - w) // 2
        mask[top:top + h, left:left + w] = False
    return Result(maps, aligned, train_seconds + synth_seconds, {**info, **how}, source=aligned, source_mask=mask)


# ---------------------------------------------------------------------------------------------
# scoring
# ---------------------------------------------------------------------------------------------
def weights_available(net: str) -> bool:
    return weight_path(net).is_file()


def normalized_cross_correlation(a: torch.Tensor, b: torch.Tensor) -> float:
    """Pearson correlation of the values of two same-shape tensors; 0 when either is constant."""
    a, b = a.flatten().double(), b.flatten().double()
    a, b = a - a.mean(), b - b.mean()
    den = float(a.norm() * b.norm())
    return float((a * b).sum()) / den if den > 1e-12 else 0.0


def _same_specular_channels(pred: MaterialMaps, true: MaterialMaps) -> tuple[MaterialMaps, MaterialMaps]:
    """Both with 3-channel specular when their channel counts differ (the consistency compares channels)."""
    if pred.specular.shape[1] == true.specular.shape[1]:
        return pred, true
    return (dataclasses.replace(pred, specular=pred.specular_rgb().contiguous()),
            dataclasses.replace(true, specular=true.specular_rgb().contiguous()))


class Scorer:
    """Scores results against one case's truth, computing the truth's VGG features once.

    Per result (module docstring): pixel-aligned map errors, ``diffuse_ncc`` and render errors when
    it has aligned maps; the synthesis metrics of :func:`matforge.eval.metrics.synthesis_metrics`
    (VGG SWD and Gram distances of renders, ``truth_consistency``, seams) of the whole result;
    ``synthesis_consistency`` against the result's source (also for cases without truth); and
    ``seam``, the mean of the four seam scores. Cases without truth get no truth-relative metric.
    ``None`` marks a metric that does not apply, or whose pretrained weights are missing.
    """

    def __init__(self, case: Case):
        self.case = case
        self.lpips_net = "alex" if weights_available("alex") else None
        self.truth_features = None
        self.truth_imprint = (imprint_scores(case.maps) if case.maps is not None and min(case.maps.shape[1:]) >= 32
                              else None)
        if case.maps is not None and weights_available("vgg"):
            with torch.no_grad():
                self.truth_features = vgg_features(synthesis_renders(case.maps, case.settings))

    def __call__(self, result: Result) -> dict[str, float | None]:
        case = self.case
        metrics: dict[str, float | None] = {}
        if case.maps is not None:
            if result.aligned is not None:
                metrics.update(map_errors(result.aligned, case.maps))
                metrics["diffuse_ncc"] = normalized_cross_correlation(luminance(result.aligned.diffuse),
                                                                      luminance(case.maps.diffuse))
                metrics.update(render_errors(result.aligned, case.maps, case.settings, lpips_net=self.lpips_net))
                if self.lpips_net is None:
                    metrics["mean/lpips"] = None
            metrics.update(swd_vgg=None, gram_vgg=None)
            if self.truth_features is not None:
                with torch.no_grad():
                    fa = vgg_features(synthesis_renders(result.maps, case.settings))
                metrics.update(swd_vgg=float(swd_features(fa, self.truth_features)),
                               gram_vgg=float(gram_features(fa, self.truth_features)))
            metrics["truth_consistency"] = cross_map_consistency(*_same_specular_channels(result.maps, case.maps))
        metrics["synthesis_consistency"] = None if result.source is None else \
            cross_map_consistency(*_same_specular_channels(result.maps, result.source), mask=result.source_mask)
        seams = seam_scores(result.maps)
        metrics.update(seams)
        metrics["seam"] = sum(seams.values()) / len(seams)
        metrics["seam/max"] = max(seams.values())
        if min(result.maps.shape[1:]) >= 32:
            # the flash is at the photo's centre; a 2x synthesis keeps the photo's pixels in its centre
            scores = imprint_scores(result.aligned if result.aligned is not None else result.maps)
            metrics.update(scores)
            if self.truth_imprint is not None and result.aligned is not None:
                metrics["imprint_vs_truth"] = imprint_vs_truth(scores, self.truth_imprint)
        return {k: (None if v is None or not math.isfinite(v) else float(v)) for k, v in metrics.items()}


# ---------------------------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------------------------
def machine_info() -> dict:
    """Date, CPU and library versions, recorded with every run."""
    model = ""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=10).stdout
        m = re.search(r"^Model name:\s*(.+)$", out, re.M)
        model = m.group(1).strip() if m else ""
    except (OSError, subprocess.SubprocessError):
        pass
    info = {"date": datetime.now(timezone.utc).astimezone().isoformat(timespec="seconds"),
            "cpu_model": model or platform.processor(), "nproc": len(os.sched_getaffinity(0)),
            "torch_threads": torch.get_num_threads(), "torch": torch.__version__, "python": platform.python_version(),
            "platform": platform.platform()}
    if torch.cuda.is_available():
        info["gpu"] = torch.cuda.get_device_name(0)
    return info


def _job_weight(method: Method, budgets: list[float | None]) -> float:
    """Expected seconds of one job, so the progress bar's ETA weighs a training as it lasts."""
    if not method.learned:
        return 2.0
    return (budgets[-1] if budgets[-1] is not None else 600.0) + 5.0 * len(budgets)


def run_bench(cases: list[Case], methods: list[str], budgets: list[float | None], *, device: str = "auto",
              progress: bool = True, on_case: Callable[[Case, list[dict], dict[str, Result]], None] | None = None
              ) -> list[dict]:
    """Run ``methods`` on ``cases``; returns one record per (case, method, budget).

    A record holds ``case``, ``method``, ``budget`` (``None`` for learning-free methods),
    ``status`` (``"ok"`` or ``"failed"``), ``error`` and ``traceback`` when failed, ``seconds``,
    ``size`` (the result's ``[H, W]``), the method's ``info`` and ``metrics``. ``on_case(case,
    records, results)`` is called after each case with its records and its results keyed by
    ``"method"`` or ``"method @ 120 s"`` (for figures; the maps are then dropped).
    """
    from matforge.progress import progress_bar

    from matforge.devices import resolve_device

    dev = str(resolve_device(device))
    specs = [METHODS[m] for m in methods]
    total = len(cases) * sum(_job_weight(s, budgets) for s in specs)
    records: list[dict] = []
    with progress_bar("bench", enabled=progress) as bar:
        task = bar.add_task("", total=total)
        done = 0.0
        for i, case in enumerate(cases):
            case_records, results = [], {}
            scorer = Scorer(case)
            for spec in specs:
                weight = _job_weight(spec, budgets)
                label = f"{case.name} ({i + 1}/{len(cases)}) · {spec.name}"
                bar.update(task, description=label, completed=done)

                def tick(seconds: float, iteration: int, base=done, weight=weight, label=label) -> None:
                    bar.update(task, completed=base + min(seconds, weight),
                               description=f"{label} · it {iteration} · {seconds:.0f} s")

                job_budgets = budgets if spec.learned else [None]
                try:
                    outs = run_gan(spec, case, budgets, dev, tick) if spec.learned else [run_baseline(spec, case)]
                    for budget, out in zip(job_budgets, outs):
                        bar.update(task, description=f"{label} · scoring")
                        rec = {"case": case.name, "method": spec.name, "budget": budget, "status": "ok",
                               "seconds": out.seconds, "size": list(out.maps.shape[1:]), "info": out.info,
                               "metrics": scorer(out)}
                        case_records.append(rec)
                        results[spec.name if budget is None else f"{spec.name} @ {budget:g} s"] = out
                except Exception as exc:  # a failed capture is reported and the run goes on
                    for budget in job_budgets[len([r for r in case_records if r["method"] == spec.name]):]:
                        case_records.append({"case": case.name, "method": spec.name, "budget": budget,
                                             "status": "failed", "error": f"{type(exc).__name__}: {exc}",
                                             "traceback": traceback.format_exc(limit=6)})
                    bar.console.print(f"[red]{case.name} · {spec.name} failed:[/red] {type(exc).__name__}: {exc}")
                done += weight
                bar.update(task, completed=done)
            records.extend(case_records)
            if on_case is not None:
                on_case(case, case_records, results)
    return records


def bench_command(suite: str, methods: str | Iterable[str], budget: str | float | None, out_dir: str | Path,
                  size: int | None = None, limit: int | None = None, force: bool = False, *,
                  device: str = "auto", threads: int | None = None, progress: bool = True,
                  seed: int | None = None) -> Path:
    """``matforge bench``: run ``methods`` over ``suite`` and write results.json, report.md and figures.

    Args:
        suite: a suite of :data:`matforge.eval.suites.SUITES`.
        methods: comma-separated names of :data:`METHODS`.
        budget: seconds of training per capture for the learned methods, one value or an increasing
            comma-separated list (``"60,120"``: quality-vs-time curves); ``None`` trains whole presets.
        out_dir: the result folder (refused when it holds results, unless ``force``).
        size: photo side in pixels (default: the suite's).
        limit: use only the first ``limit`` cases.
        seed: the simulated suites' seed (other procedural materials, other photo noise; default 0).
        device: ``auto``, ``cpu`` or ``cuda`` for the GAN.
        threads: torch CPU threads for the run (default: torch's). On a machine whose cores are
            shared, one thread can train several times faster than two that contend with other jobs.
        progress: show the progress bar.

    Returns:
        The result folder.
    """
    from matforge.eval import report
    from matforge.io import outdir

    names = parse_methods(methods)
    budgets = parse_budgets(budget)
    if threads is not None and threads < 1:
        raise UserError(f"--threads must be at least 1, got {threads}")
    out = Path(out_dir)
    outdir.check_target(out, force)
    cases = load_cases(suite, size, limit, seed)
    stage = outdir.begin(out, force)
    meta = {"command": _command_line(suite, names, budget, out, size, limit, threads, seed), "suite": suite,
            "size": size, "limit": limit, "seed": seed, "methods": names, "budgets": budgets, "device": device,
            "machine": machine_info(),
            "method_descriptions": {n: METHODS[n].description for n in names},
            "configs": {n: METHODS[n].config.to_dict() for n in names if METHODS[n].learned},
            "lpips": "alex" if weights_available("alex") else None,
            "vgg": weights_available("vgg"), "weights_hint": FETCH_HINT,
            "cases": [{"name": c.name, "size": list(c.photo.shape[-2:]), "exposure": c.settings.exposure,
                       "licence": c.licence,
                       "truth_seam": seam_scores(c.maps) if c.maps is not None else None} for c in cases]}
    records: list[dict] = []

    def on_case(case: Case, case_records: list[dict], results: dict[str, Result]) -> None:
        records.extend(case_records)
        report.material_figure(stage / "figures" / f"{case.name}.png", case, results)
        report.write_results(stage, meta, records)

    previous_threads = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        meta["machine"]["torch_threads"] = torch.get_num_threads()
        start = time.perf_counter()
        run_bench(cases, names, budgets, device=device, progress=progress, on_case=on_case)
        meta["seconds"] = time.perf_counter() - start
    finally:
        torch.set_num_threads(previous_threads)
    report.write_all(stage, meta, records)
    return outdir.commit(stage, out)


def _command_line(suite, names, budget, out, size, limit, threads, seed=None) -> str:
    parts = ["matforge", "bench", "--suite", suite, "--methods", ",".join(names)]
    if budget is not None:
        parts += ["--budget", str(budget)]
    if size is not None:
        parts += ["--size", str(size)]
    if limit is not None:
        parts += ["--limit", str(limit)]
    if threads is not None:
        parts += ["--threads", str(threads)]
    if seed is not None:
        parts += ["--seed", str(seed)]
    return " ".join(parts + ["-o", str(out)])
