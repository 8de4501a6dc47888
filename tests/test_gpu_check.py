"""scripts/gpu_check.sh runs end to end: its --dry-run does every step on the CPU with tiny sizes (CI has no GPU)."""

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_gpu_check_dry_run_prints_every_figure(tmp_path):
    """Agreement, speed per variant with the projected 20,000-iteration time, a learning curve beside the heuristic,
    the train()/resume path and both flatbed stages, all in one call; the summary lands in gpu_check.json."""
    env = {**os.environ, "PYTHON": sys.executable, "MATFORGE_THREADS": "1"}
    run = subprocess.run(["bash", str(REPO / "scripts" / "gpu_check.sh"), "--dry-run", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=600, env=env)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    out = run.stdout
    assert "CPU vs cpu" in out and "OK" in out
    assert out.count("20,000 iterations in") == 2  # fp32 and bf16
    assert "learning curve" in out and "heuristic" in out
    summary = json.loads((tmp_path / "gpu_check.json").read_text())
    assert summary["dry_run"] and summary["train_path"]["resumed"] == "completed"
    points = summary["learning_curve"]["points"]
    assert [p["iteration"] for p in points][0] == 0 and points[-1]["iteration"] == 4
    assert all(0 < p["rmse_srgb"] < 1 for p in points)
    assert out.count("flatbed small preset") == 2  # both flatbed stages, timed
    assert summary["flatbed"]["estimator"]["s_per_step"] > 0 and summary["flatbed"]["delighting"]["batch"] == 2
