"""Offline stage: turn precomputed results, descriptors or images into lake tables."""
