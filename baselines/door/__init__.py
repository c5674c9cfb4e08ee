"""Classical door detection baseline (thesis 7.5)."""
