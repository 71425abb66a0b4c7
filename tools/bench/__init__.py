"""``brake-bench``: the performance benchmarks (simulated stop, codec, SecOC, wall-clock bus)."""
