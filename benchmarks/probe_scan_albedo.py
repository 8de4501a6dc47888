"""Probe: where is the flatbed model's albedo further from the truth than the raw scan, and at which scales?

For every case of a scan suite: the albedo RMSE (linear, one least-squares gain per image, as
``matforge bench`` scores it) of the raw scan and of a model's albedo, with one gain per channel
instead, and split at a Gaussian of σ ``--sigma`` px into its low-frequency part (both blurred) and its
high-frequency rest; the channel means after the gain beside the truth's.

    .venv/bin/python benchmarks/probe_scan_albedo.py --suite scans-supertuxkart [--model RUN/model.safetensors]
"""

from __future__ import annotations

import kornia
import torch

from matforge.eval.scans import _thin, gain_aligned_rmse, least_squares_gain, raw_albedo, scan_suite
from matforge.methods.flatbed.infer import estimate
from matforge.methods.flatbed.model_io import load_model

from _suite_args import scan_suite_parser  # noqa: E402  (beside this script)


def per_channel_rmse(p: torch.Tensor, t: torch.Tensor, m: torch.Tensor) -> float:
    g = torch.tensor([least_squares_gain(p[:, c:c + 1], t[:, c:c + 1], m) for c in range(3)]).view(1, 3, 1, 1)
    return float(((g * p - t) ** 2)[m.expand_as(t)].mean().sqrt())


def main() -> None:
    ap = scan_suite_parser(__doc__)
    ap.add_argument("--model", default=None, help="a model.safetensors (default: the shipped model)")
    ap.add_argument("--sigma", type=float, default=6.0)
    a = ap.parse_args()
    torch.set_num_threads(1)
    model = load_model(a.model)
    k = int(6 * a.sigma) | 1

    def low(x: torch.Tensor) -> torch.Tensor:
        return kornia.filters.gaussian_blur2d(x, (k, k), (a.sigma, a.sigma), border_type="reflect")

    worse = 0
    cases = scan_suite(a.suite, size=a.size)
    print(f"{'case':34s} {'':6s} {'RMSE':>7s} {'per-ch':>7s} {'low':>7s} {'high':>7s}  channel means (truth last)")
    for c in cases:
        truth = _thin(c.maps)
        t, m = truth.diffuse, truth.opacity > 0.5
        rows = {"raw": raw_albedo(c.scan), "model": estimate(model, c.scan)[0].diffuse}
        errs = {}
        for name, p in rows.items():
            q = least_squares_gain(p, t, m) * p
            errs[name] = gain_aligned_rmse(p, t, m)
            lo = float(((low(q) - low(t)) ** 2).mean().sqrt())
            hi = float((((q - low(q)) - (t - low(t))) ** 2).mean().sqrt())
            means = " ".join(f"{float(v):.3f}" for v in q.mean((0, 2, 3)))
            print(f"{c.name[:34]:34s} {name:6s} {errs[name]:7.4f} {per_channel_rmse(p, t, m):7.4f} {lo:7.4f} {hi:7.4f}"
                  f"  {means}  ({' '.join(f'{float(v):.3f}' for v in t.mean((0, 2, 3)))})", flush=True)
        worse += errs["model"] > errs["raw"]
    print(f"model's albedo worse than the raw scan's on {worse} of {len(cases)}")


if __name__ == "__main__":
    main()
