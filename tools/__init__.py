"""The edge of the emulator: the command-line tools, one subpackage per feature.

``study`` (``brake-study``), ``jitter`` (``brake-jitter``), ``bench`` (``brake-bench``) and
``nodes`` (``brake-ecu``, ``brake-plant``, ``brake-keygen``) are the features; ``common`` (run
building, the presets table, metrics, CLI helpers, progress, versions, network namespaces) and
``campaign`` (fault and attack cases, their criteria and the runner of many cases) are the shared
layer. A feature imports only the shared layer and itself (``tests/test_boundaries.py``).
"""
