"""Classical free-space baselines (thesis ch. 2): experts, combiners, online self-supervised selection."""
