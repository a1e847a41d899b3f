"""The child process that runs one job (ARCHITECTURE decision 4).

Exit codes: 0 succeeded, 3 permanent failure, 4 retryable failure; the message goes to
the result file named on the command line. Any other exit (a crash, a signal, the memory
limit) is treated by the parent as a retryable crash.
"""

from __future__ import annotations

import json
import sys
import traceback
from pathlib import Path

EXIT_OK, EXIT_FAILED, EXIT_RETRY = 0, 3, 4


def main(argv: list[str]) -> int:
    job_json, worker_id, result_path = argv[1], argv[2], Path(argv[3])
    from worker.threads import apply_thread_limits

    apply_thread_limits()  # the count the runner chose for this slot (EGOCART_JOB_THREADS)
    from backend.core.settings import get_settings
    from backend.jobs.queue import ClaimedJob, JobQueue
    from worker.jobs.context import JobContext
    from worker.jobs.errors import JobFailed, JobRetryable
    from worker.jobs.registry import resolve

    settings = get_settings()
    job = ClaimedJob(**json.loads(job_json))
    queue = JobQueue(settings.sqlalchemy_url, lease_seconds=settings.job_lease_seconds)
    ctx = JobContext(job=job, worker_id=worker_id, settings=settings, queue=queue)

    def result(code: int, message: str) -> int:
        result_path.write_text(message)
        return code

    try:
        handler = resolve(settings, job.kind)
        handler(ctx)
    except JobFailed as exc:
        return result(EXIT_FAILED, str(exc))
    except JobRetryable as exc:
        return result(EXIT_RETRY, str(exc))
    except MemoryError:
        return result(EXIT_RETRY, "ran out of memory (the job's memory limit was reached)")
    except LookupError as exc:
        return result(EXIT_FAILED, str(exc))
    except Exception as exc:
        traceback.print_exc()
        return result(EXIT_RETRY, f"internal error: {type(exc).__name__}: {exc}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main(sys.argv))
