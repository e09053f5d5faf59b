"""Quality gates: screening, semantic, geometric."""
