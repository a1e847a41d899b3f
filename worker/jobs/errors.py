"""Errors a job handler raises to end its job with words a person can act on."""


class JobFailed(Exception):
    """A permanent failure: retrying will not help (bad input, missing model)."""


class JobRetryable(Exception):
    """A transient failure: the queue retries it with backoff."""
