"""Layer 4, evaluation: row-skip metrics (an env wrapper and aggregation) and bird's-eye plots."""
