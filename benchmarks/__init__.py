"""Benchmark commands: ``python -m benchmarks.<name>`` prints one JSON line of measured figures."""
