"""Benchmarks users can run: controller latency and a randomized scenario suite."""
