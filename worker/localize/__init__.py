"""Localization: backbone features, pose/zone heads, retrieval and the sequence smoother."""
