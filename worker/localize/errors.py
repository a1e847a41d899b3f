"""Errors a person can act on."""

from __future__ import annotations


class LocalizationError(RuntimeError):
    """Bad input or missing model for localization; the message is meant for a person."""
