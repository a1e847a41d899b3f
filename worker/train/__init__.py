"""Training a store's localization model from mapping runs (ARCHITECTURE decision 7)."""
