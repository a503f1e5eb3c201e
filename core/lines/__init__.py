"""Feature lines: the detected points chained into polylines.

``chaining`` runs the steps (``feature_lines()``, ``FeatureLines``); ``graph``,
``bridging``, ``cutting`` and ``smoothing`` are the steps; ``parameters``
holds ``LineParameters``. Nothing is imported here, so that ``core`` stays
importable without scipy.
"""
