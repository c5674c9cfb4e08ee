"""Evaluation on real images (never training): ZInD panoramas as synthetic catadioptric views, OCamCalib mirror images."""
