"""Classical semantic segmentation baseline (thesis ch. 4)."""
