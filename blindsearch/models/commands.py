"""CLI: ``blindsearch fit`` and ``blindsearch import-model``.

Both write a model directory ``MODEL/`` atomically (built under a temporary sibling and
renamed at the end): ``model.json`` + ``gmm.npz`` (see :mod:`blindsearch.models.files`),
``config.json`` (the resolved configuration) and a report (``fit_report.json`` +
``bic.png``, or ``import_report.json``).
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from blindsearch.argtypes import unit_or_keyword
from blindsearch.errors import BadInput
from blindsearch.inputs import file_sha256, read_json_object
from blindsearch.provenance import stamp

U_FEATURE_CHOICES = ("H_upper", "sigma_max", "H_lower")


def _bounds(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO,HI (two numbers), got {text!r}") from None
    if not hi > lo:
        raise argparse.ArgumentTypeError(f"expected LO < HI, got {text!r}")
    return lo, hi


def _quantile_or_none(text: str) -> float | None:
    return unit_or_keyword(text, ("none",))  # type: ignore[return-value]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``fit`` and ``import-model`` to the ``blindsearch`` command line."""
    p = subparsers.add_parser(
        "fit", help="fit the 7-D policy GMM to training triples (BIC per segment + joint EM)",
        description="Segment the triples (air / on-table by heading), pick K per segment by "
                    "BIC, concatenate the segment models and refit by EM on all triples.")
    p.add_argument("triples", type=Path, metavar="TRIPLES", help="triples Parquet file")
    p.add_argument("--out", type=Path, required=True, metavar="MODEL",
                   help="output model directory")
    p.add_argument("--seed", type=int, default=0, help="seed of every EM fit (default 0)")
    p.add_argument("--workers", type=int, default=0,
                   help="worker processes for the BIC sweep (0: all cores; default)")
    p.add_argument("--k-min", type=int, default=1, help="smallest K per segment (default 1)")
    p.add_argument("--k-max", type=int, default=40, help="largest K per segment (default 40)")
    p.add_argument("--k-step", type=int, default=1, help="K step of the sweep (default 1)")
    p.add_argument("--patience", type=int, default=10,
                   help="stop a segment's sweep this many K past its best BIC "
                        "(0: sweep the whole range; default 10)")
    p.add_argument("--n-init", type=int, default=1,
                   help="k-means initialisations per EM fit (default 1)")
    p.add_argument("--restarts", type=int, default=3,
                   help="independently seeded fits at each segment's chosen K, best kept "
                        "(default 3)")
    p.add_argument("--u-feature", choices=U_FEATURE_CHOICES, default="H_upper",
                   help="belief quantity used as U (default H_upper, the paper's)")
    p.add_argument("--u-bounds", type=_bounds, default=None, metavar="LO,HI",
                   help="raw U mapped to [0,1] (default: the training data's min,max)")
    p.add_argument("--u-floor-quantile", type=_quantile_or_none, default=0.1, metavar="Q",
                   help="record the Q quantile of the training U as the model's u_floor, "
                        "the U the controllers condition on at least (default 0.1; none)")
    p.add_argument("--segmentation", default="air+heading",
                   help="segmentation rule: air+heading (default), air+table, none")
    p.add_argument("--max-iter", type=int, default=100, help="EM iterations per fit (100)")
    p.add_argument("--final-max-iter", type=int, default=100,
                   help="EM iterations of the joint refit")
    p.add_argument("--scene-name", default=None,
                   help="scene name to record (default: from the triples' config, if any)")
    p.set_defaults(func=cmd_fit)

    p = subparsers.add_parser(
        "import-model", help="import an authors' (Chambrier & Billard) ASCII GMM model",
        description="Read pi.txt, mu.txt, sigma.txt; repair non-PSD components (with a "
                    "warning); record the U scaling.")
    p.add_argument("directory", type=Path, metavar="DIR", help="folder with pi/mu/sigma")
    p.add_argument("--out", type=Path, required=True, metavar="MODEL",
                   help="output model directory")
    p.add_argument("--u-feature", choices=U_FEATURE_CHOICES, default="H_upper",
                   help="belief quantity fed as U at run time (default H_upper)")
    p.add_argument("--u-bounds", type=_bounds, default=None, metavar="LO,HI",
                   help="raw U values mapped to 0 and 1 (default: see docs/models.md)")
    p.add_argument("--eig-floor", type=float, default=2e-5,
                   help="eigenvalue floor of repaired covariances (default 2e-5)")
    p.add_argument("--scene-name", default="chambrier2013", help="scene name to record")
    p.set_defaults(func=cmd_import)




def _scene_from_config(triples: Path) -> str:
    cfg = triples.with_name(triples.name + ".config.json")
    try:  # only a default for the model's scene name: an unreadable config gives none
        data = read_json_object(cfg)
    except BadInput:
        return ""
    for key in ("scene_name", "scene"):
        v = data.get(key) if isinstance(data, dict) else None
        if isinstance(v, str):
            return v
        if isinstance(v, dict) and isinstance(v.get("name"), str):
            return v["name"]
    return ""


def cmd_fit(args: argparse.Namespace) -> int:
    """``blindsearch fit TRIPLES --out MODEL``."""
    import pandas as pd

    from blindsearch.models.files import save
    from blindsearch.models.fit import fit_policy, plot_bic
    from blindsearch.outputs import atomic_directory, write_json
    from blindsearch.parallel import resolve_workers

    path: Path = args.triples
    if not path.is_file():
        raise BadInput("no such file", path)
    for name in ("k_min", "k_max", "k_step", "n_init", "restarts", "max_iter",
                 "final_max_iter"):
        if getattr(args, name) < 1:
            raise BadInput("must be >= 1", None, f"option --{name.replace('_', '-')}")
    if args.patience < 0:
        raise BadInput("must be >= 0", None, "option --patience")
    if args.k_max < args.k_min:
        raise BadInput("--k-max is below --k-min", None, "option --k-max")
    try:
        triples = pd.read_parquet(path)
    except Exception as e:  # noqa: BLE001 - any reader failure is bad input
        raise BadInput(f"cannot read as Parquet ({type(e).__name__}: {e})", path) from None
    scene_name = args.scene_name if args.scene_name is not None else _scene_from_config(path)
    k_values = list(range(args.k_min, args.k_max + 1, args.k_step))
    workers = resolve_workers(args.workers)
    model, report = fit_policy(
        triples, u_feature=args.u_feature, u_bounds=args.u_bounds,
        segmentation=args.segmentation, k_values=k_values, n_init=args.n_init,
        n_restarts_chosen=args.restarts, patience=args.patience,
        max_iter=args.max_iter, final_max_iter=args.final_max_iter, seed=args.seed,
        workers=workers, scene_name=scene_name, source=str(path),
        provenance={"triples_file": str(path.resolve()), "triples_sha256": file_sha256(path)},
        u_floor_quantile=args.u_floor_quantile)
    config = {
        "command": "fit", "triples": str(path.resolve()), "out": str(args.out),
        "seed": args.seed, "workers": workers, "k_values": k_values, "n_init": args.n_init,
        "restarts": args.restarts, "patience": args.patience,
        "u_feature": args.u_feature, "u_bounds": list(report.u_bounds),
        "u_bounds_source": "given" if args.u_bounds else "training data min/max",
        "u_floor_quantile": args.u_floor_quantile, "u_floor": report.u_floor,
        "segmentation": args.segmentation, "max_iter": args.max_iter,
        "final_max_iter": args.final_max_iter, "scene_name": scene_name,
    }
    with atomic_directory(args.out) as tmp:
        save(model, tmp)
        write_json(tmp / "fit_report.json", report.to_dict())
        plot_bic(report, tmp / "bic.png")
        write_json(tmp / "config.json", stamp(config))
    seg = ", ".join(f"{k}={v}" for k, v in report.k_per_segment.items())
    print(f"fitted {report.n_triples} triples: K per segment {seg}; total K {report.total_k}; "
          f"log-likelihood/triple {report.log_likelihood_init:.4f} (init) -> "
          f"{report.log_likelihood_final:.4f}; wrote {args.out}", file=sys.stderr)
    return 0


def cmd_import(args: argparse.Namespace) -> int:
    """``blindsearch import-model DIR --out MODEL``."""
    from blindsearch.models.chambrier import ModelRepairWarning, import_chambrier
    from blindsearch.models.files import save
    from blindsearch.outputs import atomic_directory, write_json

    if not args.eig_floor > 0:
        raise BadInput("must be > 0", None, "option --eig-floor")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ModelRepairWarning)
        model = import_chambrier(args.directory, u_bounds=args.u_bounds,
                                 u_feature=args.u_feature, eig_floor=args.eig_floor,
                                 scene_name=args.scene_name)
    for w in caught:
        print(f"blindsearch import-model: warning: {w.message}", file=sys.stderr)
    config = {"command": "import-model", "directory": str(Path(args.directory).resolve()),
              "out": str(args.out), "u_feature": args.u_feature,
              "u_bounds": list(model.u_bounds), "eig_floor": args.eig_floor,
              "scene_name": args.scene_name}
    with atomic_directory(args.out) as tmp:
        save(model, tmp)
        write_json(tmp / "import_report.json",
                   {"n_components": model.n_components, "repairs": model.provenance["repairs"],
                    "u_bounds": list(model.u_bounds), "u_feature": model.u_feature})
        write_json(tmp / "config.json", stamp(config))
    print(f"imported {model.n_components} components ({len(model.provenance['repairs'])} "
          f"repaired); wrote {args.out}", file=sys.stderr)
    return 0
