"""Experiments: expert training, the teach pipeline, benchmarks."""
