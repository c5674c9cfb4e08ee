"""Datasets: shards, manifests, generation, inspection and contact sheets."""
