"""Classical place-category baselines (thesis ch. 6)."""
