"""blindsearch: learn search policies from demonstrations made without vision.

The package is layered as the pipeline (see README): ``scene`` and ``models`` depend on
nothing else of ours, ``belief`` on ``scene``, ``synth`` on ``belief``, ``control`` on
``scene``, ``belief`` and ``models``; ``viz`` and ``cli`` sit on top.
"""

__version__ = "0.1.0"
