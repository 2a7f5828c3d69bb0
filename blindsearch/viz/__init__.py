"""Rerun recordings (and headless PNG renders) of every stage of blindsearch.

Nothing in blindsearch imports this package except the command line and the demo (the top
of the stack). The entry points are imported lazily so that ``blindsearch --help`` does not
load rerun:

* :func:`record_dataset` (``blindsearch.viz.dataset_view``): a demonstration over time,
  optionally with its reconstructed belief;
* :func:`record_model` (``blindsearch.viz.model_view``): a policy model (Figures 4 and 8);
* :func:`record_rollout` / :func:`record_rollouts` (``blindsearch.viz.rollout_view``): a
  closed-loop run of the arm (Figure 9);
* :func:`record_demo`: all of them for the demo's outputs, with PNG renders.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["read_summary", "record_dataset", "record_demo", "record_model", "record_rollout",
           "record_rollouts"]


def __getattr__(name: str) -> Any:
    if name == "record_dataset":
        from blindsearch.viz.dataset_view import record_dataset

        return record_dataset
    if name == "record_model":
        from blindsearch.viz.model_view import record_model

        return record_model
    if name == "record_rollout":
        from blindsearch.viz.rollout_view import record_rollout

        return record_rollout
    if name == "read_summary":
        from blindsearch.viz.recording import read_summary

        return read_summary
    raise AttributeError(f"module 'blindsearch.viz' has no attribute {name!r}")


def record_rollouts(rollout_dirs: list[str | Path] | tuple[str | Path, ...], out_dir: str | Path,
                    *, model: Any = None, run: int = 0, png: bool = True,
                    **params: Any) -> list[Path]:
    """One rollout recording per directory: ``out_dir/rollout_<dirname>.rrd`` (+ ``.png``)."""
    from blindsearch.viz.rollout_view import record_rollout

    out_dir = Path(out_dir)
    paths = []
    for d in rollout_dirs:
        name = Path(d).name
        rrd = out_dir / f"rollout_{name}.rrd"
        record_rollout(d, rrd, run=run, model=model,
                       png=out_dir / f"rollout_{name}.png" if png else None, **params)
        paths.append(rrd)
    return paths


def record_demo(out_dir: str | Path, *, dataset: str | Path | None = None,
                triples: str | Path | None = None, model: str | Path | None = None,
                rollout_dirs: list[str | Path] | tuple[str | Path, ...] = (),
                episode: int = 0, particles_every: int = 1, max_particles: int = 1000,
                png: bool = True) -> list[Path]:
    """Write every recording the demo's outputs allow, into ``out_dir``; returns the ``.rrd`` paths.

    * ``dataset.rrd`` (dataset view of ``episode``; with the belief overlay, particles
      re-run, when ``triples`` is given), if ``dataset``;
    * ``model.rrd``, if ``model``;
    * ``rollout_<name>.rrd`` for each of ``rollout_dirs`` (modes drawn with ``model``).

    With ``png`` each also gets the headless render ``<same name>.png``. Open a recording
    with ``rerun OUT_DIR/dataset.rrd``.
    """
    from blindsearch.viz.dataset_view import record_dataset
    from blindsearch.viz.model_view import record_model

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    dec = {"particles_every": particles_every, "max_particles": max_particles}
    if dataset is not None:
        paths.append(record_dataset(dataset, out_dir / "dataset.rrd", episode=episode,
                                    triples=triples, png=out_dir / "dataset.png" if png else None,
                                    **dec))
    if model is not None:
        paths.append(record_model(model, out_dir / "model.rrd",
                                  png=out_dir / "model.png" if png else None))
    if rollout_dirs:
        paths += record_rollouts(rollout_dirs, out_dir, model=model, png=png, **dec)
    return paths
