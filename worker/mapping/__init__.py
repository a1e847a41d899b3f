"""Store onboarding: label mapping videos by Structure from Motion, place them on the floor plan.

No poses are read anywhere in this package: a mapping run is a video plus its depth stream.
"""
