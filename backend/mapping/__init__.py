"""Mapping videos: a store's own onboarding footage, labelled by SfM (worker/mapping), never
counted as shopper sessions."""
