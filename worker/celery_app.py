"""The Celery worker application: `celery -A worker.celery_app worker`.

Importing this module registers the job task; the solver code is imported lazily per job.
Each worker's main process also runs the orphan reaper (jobs left `running` by a killed
worker are re-sent; see worker/jobs/lease.py).
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import threading

# BLAS threads only add system time on these small factorizations (DESIGN.md conventions).
os.environ.setdefault("OMP_NUM_THREADS", "1")

from celery.signals import worker_process_init, worker_ready, worker_shutdown  # noqa: E402

from backend.settings import get_settings  # noqa: E402
from backend.taskqueue import RUN_JOB_TASK, make_celery, send_job  # noqa: E402
from worker.proc import die_with_parent  # noqa: E402

log = logging.getLogger(__name__)
settings = get_settings()
settings.check()
celery_app = make_celery(settings)
_reaper_stop = threading.Event()
_warmups: list[subprocess.Popen] = []  # the background compile (_warm_up_compiled_code)
DB_RETRY_S = 2.0


@celery_app.task(
    name=RUN_JOB_TASK, bind=True, acks_late=True, reject_on_worker_lost=True, max_retries=None
)
def run_job_task(self, job_id: int) -> None:  # noqa: ANN001 - celery Task
    from sqlalchemy.exc import OperationalError

    from worker.jobs.runner import Busy, run_job

    try:
        run_job(job_id, settings)
    except Busy as exc:
        # A duplicate delivery while a live worker runs the job: look again once its lease
        # could have expired (the first run finishing makes the retry a no-op).
        raise self.retry(exc=exc, countdown=settings.job_stale_after_s) from exc
    except OperationalError as exc:
        # The database is unreachable (restarting): the message must outlive the outage,
        # or a queued job would never run.
        raise self.retry(exc=exc, countdown=DB_RETRY_S) from exc


@worker_process_init.connect
def _fresh_connections(**_: object) -> None:
    # Pool processes are forked: never share the parent's database connections.
    from backend.db.engine import get_engine
    from worker.jobs.runner import watch_stop_signals

    get_engine(settings.effective_database_url).dispose(close=False)
    watch_stop_signals()


def _reaper_loop() -> None:
    from redis.exceptions import ConnectionError as RedisConnectionError
    from sqlalchemy.exc import OperationalError

    from worker.jobs.runner import reap_orphans, resend_lost_messages

    try:
        _warm_up_compiled_code()
    except Exception:
        log.exception("the compiled-code warm-up did not start")

    interval = max(1.0, settings.job_stale_after_s / 2)

    def send(job_id: int) -> None:
        send_job(celery_app, job_id, settings.queue)

    while True:
        try:
            with celery_app.connection_for_write() as conn:
                resend_lost_messages(settings, conn.default_channel.client, send)
            reap_orphans(settings, send)
        except (OperationalError, RedisConnectionError) as exc:  # restarting: try next pass
            log.warning("orphan reaper pass skipped: %s", exc)
        except Exception:
            log.exception("orphan reaper pass failed")
        if _reaper_stop.wait(interval):
            return


@worker_ready.connect
def _start_reaper(**_: object) -> None:
    threading.Thread(target=_reaper_loop, name="startlab-reaper", daemon=True).start()


def _warm_up_compiled_code() -> None:
    """Compile the problems' interval functions in the background at the lowest priority
    (worker/problems/warmup.py); STARTLAB_JIT_WARMUP=0 skips it. Called from the reaper's
    thread before its loop: importing the solver package from two threads at once raced
    (KeyError 'worker.ocp' killed the reaper)."""
    from worker.ocp.compiled import jit_enabled

    if os.environ.get("STARTLAB_JIT_WARMUP", "1") == "0" or not jit_enabled():
        return

    def niced_and_bound() -> None:  # before exec, no threads in between
        os.nice(19)
        # its own session (a signal to the worker's group does not interrupt a compile), so
        # it must end with the worker itself: found left compiling after `startlab up` stopped
        die_with_parent()

    proc = subprocess.Popen(
        [sys.executable, "-m", "worker.problems.warmup"],
        preexec_fn=niced_and_bound,  # noqa: PLW1509
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    _warmups.append(proc)
    # reaped when it ends (no zombie under the worker)
    threading.Thread(target=proc.wait, name="startlab-warmup", daemon=True).start()


@worker_shutdown.connect
def _stop_reaper(**_: object) -> None:
    _reaper_stop.set()
    for proc in _warmups:  # a warm-up still compiling ends with the worker
        if proc.poll() is None:
            proc.terminate()
