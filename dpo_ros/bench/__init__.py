"""Benchmarks (python -m dpo_ros.bench)."""
