"""Junction identification and the topological map."""
