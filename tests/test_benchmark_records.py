"""A benchmark script's record names the command that reproduces it: the recorded command parses back to the same
options (boolean options as bare flags, underscores as dashes)."""

from __future__ import annotations

import importlib
import json
import shlex
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def test_the_recorded_command_parses_back_to_the_same_options(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    suite_args = importlib.import_module("_suite_args")
    ap = suite_args.suite_parser("a probe")
    ap.add_argument("--pipelines", default="k1_q90")
    ap.add_argument("--lobes-only", action="store_true")
    ap.add_argument("--calibrated", action="store_true")
    for argv in (["--suite", "supertuxkart", "--lobes-only"], ["--seed", "1", "--pipelines", "k3_q85,k0_q0"],
                 ["--calibrated", "--size", "128"]):
        args = ap.parse_args(argv)
        suite_args.write_record(tmp_path / "r.json", "probe.py", args, summary={})
        command = json.loads((tmp_path / "r.json").read_text())["command"]
        script, *options = shlex.split(command)
        assert script == "benchmarks/probe.py"
        assert ap.parse_args(options) == args, command
