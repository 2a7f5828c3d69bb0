"""blindsearch.synth: simulated blind demonstrators that act on their own belief.

* :mod:`~blindsearch.synth.world` the true hand (slides on the table, senses by touch,
  drifting odometry);
* :mod:`~blindsearch.synth.belief` the demonstrator's own particle-filter belief;
* :mod:`~blindsearch.synth.demonstrator` its strategies (a function of its observations);
* :mod:`~blindsearch.synth.population` subjects and trials as random draws;
* :mod:`~blindsearch.synth.protocol` subjects x trials x start regions, seeded tasks;
* :mod:`~blindsearch.synth.summary` success, paths, strategies, the trajectory plot;
* :func:`synthesize` all of it into a dataset directory (``blindsearch synth``).
"""

from __future__ import annotations

from typing import Any


def synthesize(*args: Any, **kwargs: Any) -> Any:
    """See :func:`blindsearch.synth.commands.synthesize` (imported lazily)."""
    from blindsearch.synth.commands import synthesize as _synthesize

    return _synthesize(*args, **kwargs)


__all__ = ["synthesize"]
