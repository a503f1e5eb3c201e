"""What only the benchmarks and tests use: the PCEDNet benchmark
(``benchmark``), ground-truth curves (``curve_truth``), point and line
metrics (``metrics``, ``line_metrics``) and the test shapes (``shapes``).
The product (core's detect and lines, the Blender operators) never imports
it, and the extension zip leaves it out."""
