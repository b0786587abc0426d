"""tv_common: what every node of the graph shares (topics, parameters, runtime, diagnostics)."""
