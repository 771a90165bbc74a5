"""The experiments behind ``anticipate bench``: one module per bench (nav, carry, perception,
perf), their shared helpers, the navigation experiment's tree and the tick profiler."""
