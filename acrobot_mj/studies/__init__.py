"""Studies: reproduction of the paper, parameter search, comparison, robustness, benchmarks, metrics."""
