"""MultiPark: a multimodal, multi-segment learned parking planner.

The package is organised by concept:

- :mod:`multipark.vehicle` — vehicle parameters and footprint.
- :mod:`multipark.geometry` — SE(2) poses and curvature-chunk integration (numpy and torch).
- :mod:`multipark.scenes` — the scene data model and the procedural garage engine.
- :mod:`multipark.io` — validated scene / plan JSON v1 reading and atomic writing.
- :mod:`multipark.bev` — bird's-eye-view rasters (OCC, PSD, target, ESDF).
- :mod:`multipark.collision` — exact (shapely) and fast (grid) collision checking.
- :mod:`multipark.checks` — kinematic path validity and cover rate (the expert's and the metrics' checks).
- :mod:`multipark.metrics` — the paper's metrics.
- :mod:`multipark.viz` — pictures of scenes and plans.
- :mod:`multipark.cli` — the ``multipark`` command line.
"""

__version__ = "0.1.0"
