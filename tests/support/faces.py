"""The drawn test face lives in worker.privacy.drawn (the face-detector sweep uses it too)."""

from worker.privacy.drawn import face_image

__all__ = ["face_image"]
