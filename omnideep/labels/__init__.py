"""Self-supervised labels from depth (thesis 2.3.1, 2.4.2, 4.7): range camera and omni depth."""
