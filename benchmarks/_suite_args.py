"""The command-line options the stationary-fit benchmarks share, and how they write their records
(imported by the scripts beside it)."""

from __future__ import annotations

import argparse

#: The photo suites with ground truth the scripts run on.
SUITES = ["procedural", "supertuxkart", "glmark2", "cube2", "0ad"]


def suite_parser(doc: str | None) -> argparse.ArgumentParser:
    """A parser with ``--suite``, ``--seed``, ``--size`` (256) and ``--threads`` (1); a script adds its own."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--suite", default="procedural", choices=SUITES)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--threads", type=int, default=1)
    return ap


def suite_cases(args: argparse.Namespace) -> list:
    """The cases of ``--suite`` at ``--size`` (``--seed`` for the procedural suite, whose materials it draws)."""
    from matforge.eval.suites import load_suite

    return load_suite(args.suite, size=args.size, **({"seed": args.seed} if args.suite == "procedural" else {}))


def suite_stem(args: argparse.Namespace) -> str:
    """A record's name for ``--suite`` (``_seed{N}`` for the procedural suite, ``_{size}px`` for a size other
    than 256), so that runs of other seeds or sizes do not overwrite each other."""
    return (args.suite + (f"_seed{args.seed}" if args.suite == "procedural" else "")
            + ("" if args.size == 256 else f"_{args.size}px"))


def scan_suite_parser(doc: str | None) -> argparse.ArgumentParser:
    """A parser for the scan-suite probes: ``--suite`` (scans-supertuxkart) and ``--size`` (256); a script adds
    its own."""
    ap = argparse.ArgumentParser(description=(doc or "").split("\n")[0])
    ap.add_argument("--suite", default="scans-supertuxkart")
    ap.add_argument("--size", type=int, default=256)
    return ap


def add_model_kind(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """``--kind`` (which shipped flatbed model: for a scan alone, for a told lamp, for back-lit scans) and ``--model``
    (a model file instead), for the scan probes that run one model."""
    ap.add_argument("--kind", default="lamp", choices=["ship", "lamp", "backlit"],
                    help="the shipped model for a scan alone, for a told lamp, or for back-lit scans (given them)")
    ap.add_argument("--model", default=None, help="a model.safetensors instead of the shipped one of --kind")
    return ap


def kind_model(args: argparse.Namespace):
    """The flatbed model :func:`add_model_kind`'s options name."""
    from matforge.methods.flatbed.model_io import load_model

    return load_model(args.model, backlit=args.kind == "backlit", lamp=args.kind == "lamp")


def write_record(out, script: str, args: argparse.Namespace, **payload) -> None:
    """Write a script's JSON record to ``out``: the command that reproduces it (``script`` with ``args``), the
    machine, then ``payload``; and say where it went."""
    import json
    from pathlib import Path

    from matforge.eval.bench import machine_info

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    def option(k: str, v) -> list[str]:
        flag = "--" + k.replace("_", "-")
        if isinstance(v, bool):
            return [flag] if v else []
        return [f"{flag} {x}" for x in (v if isinstance(v, list) else [v])]

    command = f"benchmarks/{script} " + " ".join(o for k, v in vars(args).items() if v is not None for o in option(k, v))
    out.write_text(json.dumps({"command": command, "machine": machine_info(), **payload}, indent=1))
    print(f"wrote {out}")


def config_fields(assignments: list[str] | str | None) -> dict:
    """``FIELD=VALUE`` (one, or a list of them: ``--set`` given more than once) as keyword arguments of
    :class:`matforge.methods.stationary.StationaryConfig`, typed by the field's annotation
    (``fitted=diffuse,relief_gain`` gives a tuple; booleans read ``1``/``true``/``yes``; ``none`` sets an optional
    field to None); {} for None."""
    import dataclasses

    from matforge.methods.stationary import StationaryConfig

    if not assignments:
        return {}
    fields = {f.name: str(f.type) for f in dataclasses.fields(StationaryConfig)}
    out: dict = {}
    for assignment in [assignments] if isinstance(assignments, str) else assignments:
        key, _, value = assignment.partition("=")
        if key not in fields:
            raise SystemExit(f"--set: StationaryConfig has no field {key!r}")
        annotation = fields[key]
        if key == "fitted":
            out[key] = tuple(value.split(","))
        elif value.lower() == "none" and "None" in annotation:
            out[key] = None
        elif annotation.startswith("bool"):   # bool("0") would be True
            out[key] = value.lower() in ("1", "true", "yes")
        else:
            try:
                out[key] = {"int": int, "float": float}.get(annotation.split(" |")[0], str)(value)
            except ValueError:
                raise SystemExit(f"--set {key}: {value!r} is not a {annotation}") from None
    return out


def set_stem(assignments: list[str] | None) -> str:
    """The part of a record's file name that names the ``--set`` options ("" for none)."""
    return "".join("_" + a.replace("=", "_").replace(",", "+") for a in assignments or [])


def print_case_row(name: str, row: dict[str, float]) -> None:
    """One case's line of a scan probe: its name, then each column's value."""
    print(f"{name:44s} " + "  ".join(f"{k} {v:.4f}" for k, v in row.items()), flush=True)


def print_mean_row(rows: list[dict[str, float]], reference: str = "raw", compared: tuple[str, ...] | None = None
                   ) -> None:
    """The suite's mean line of a scan probe: each column's mean and, for the columns of ``compared`` (default:
    all), its change against ``reference``'s."""
    import statistics

    mean = {k: statistics.mean(r[k] for r in rows) for k in rows[0]}
    print("mean" + " " * 41 + "  ".join(
        f"{k} {v:.4f}" + (f" ({100 * (v / mean[reference] - 1):+.1f}%)" if compared is None or k in compared else "")
        for k, v in mean.items()))
