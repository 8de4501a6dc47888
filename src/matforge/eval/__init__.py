"""Evaluation: metrics, pretrained feature networks, ground-truth suites and baselines.

- :mod:`~matforge.eval.metrics`: pixel-aligned map errors, render errors under novel lights and view
  (RMSE, SSIM, LPIPS), and synthesis metrics (VGG16 SWD and Gram distances, cross-map consistency,
  tileability);
- :mod:`~matforge.perceptual.features`: VGG16 / AlexNet feature extractors and LPIPS in torch;
- :mod:`~matforge.perceptual.weights`: fetching their ImageNet / LPIPS weights once (``matforge weights
  fetch``) as safetensors, with no downloads at run time;
- :mod:`~matforge.eval.suites`: seeded procedural, SuperTuxKart, glmark2 and photo suites;
- :mod:`~matforge.quilting` and :mod:`~matforge.eval.baselines`: image quilting and the flat,
  heuristic, brute-force (per-map synthesis, the paper's Sec. 4.2) and joint-quilt (all maps
  synthesised together, its control) baselines.
"""
