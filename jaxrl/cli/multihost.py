"""Several processes (hosts) training one sweep: ``jax.distributed`` set-up and a watchdog.

With ``--coordinator-address HOST:PORT --num-processes N --process-id I`` every process runs
the same command; the batch of each chunk is sharded over the devices of all processes and
every process sees every metric (all-gathered). Process 0 writes the run directory's files
(config, metrics, summary, plots) and holds its lock; orbax checkpoints and final carries are
written by every process (its shards), so the directory must be on a file system that all
processes share.

On CPU the cross-process collectives use gloo. A process that dies is reported by the others:
:class:`Watchdog` ends a process (exit status 4, with a message naming the step it was
waiting at) when no step of the run completes within ``--multihost-timeout`` seconds. JAX's
own coordination service would end it too, by an abort, after twice that timeout without
heartbeats (set longer so that the watchdog's message comes first).
"""

from __future__ import annotations

import os
import re
import sys
import threading
import time

from jaxrl.cli.options import RunOptions

EXIT_PEER_LOST = 4


def wanted(opts: RunOptions) -> bool:
    return bool(
        opts.coordinator_address or opts.num_processes or os.environ.get("JAX_COORDINATOR_ADDRESS")
    )


def initialize(opts: RunOptions) -> None:
    """``jax.distributed.initialize`` from the run options (nothing for one process)."""
    import jax

    if not wanted(opts):
        return
    timeout = int(opts.multihost_timeout)
    platforms = os.environ.get("JAX_PLATFORMS", "") or str(jax.config.jax_platforms or "")
    if platforms.startswith("cpu") or not platforms:
        # CPU devices need a cross-process collectives backend (harmless for GPU runs).
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(
        coordinator_address=opts.coordinator_address,
        num_processes=opts.num_processes,
        process_id=opts.process_id,
        initialization_timeout=timeout,
        # (longer than the watchdog's, so that a lost peer is reported by the watchdog's
        # message rather than by the coordination service's abort)
        heartbeat_timeout_seconds=2 * timeout + 10,
    )


class Watchdog:
    """Ends the process when :meth:`pet` is not called for ``timeout_s`` seconds (a peer
    died, so a collective will never return): a one-line message, exit status 4."""

    def __init__(self, timeout_s: float, stream=None):
        self.timeout_s = timeout_s
        self.stream = stream or sys.stderr
        self.what = "start-up"
        self._last = time.monotonic()
        self._paused = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)

    def start(self) -> Watchdog:
        self._thread.start()
        return self

    def pet(self, what: str) -> None:
        """Progress was made; the next wait is for ``what``."""
        self._last, self.what, self._paused = time.monotonic(), what, False

    def pause(self, what: str) -> None:
        """Local work of unknown length follows (compiling): no deadline until :meth:`pet`."""
        self.what, self._paused = what, True

    def _watch(self) -> None:
        while not self._stop.wait(min(1.0, self.timeout_s / 4)):
            if not self._paused and time.monotonic() - self._last > self.timeout_s:
                import jax

                print(
                    f"jaxrl: error: process {jax.process_index()} of {jax.process_count()} made "
                    f"no progress for {self.timeout_s:.0f}s (waiting at: {self.what}); another "
                    "process has probably died. Exiting; resume with --resume once all "
                    "processes can run again",
                    file=self.stream,
                    flush=True,
                )
                os._exit(EXIT_PEER_LOST)

    def stop(self) -> None:
        self._stop.set()


_COLLECTIVE_FAILURE = re.compile(r"gloo|nccl|collective|connection reset|heartbeat", re.I)


def exit_if_peer_lost(exc: BaseException, stream=None) -> None:
    """In a run of several processes, a collective that failed because a peer died (gloo's
    "Connection reset by peer", NCCL errors) ends this process the watchdog's way: one line,
    exit status 4. ``os._exit`` skips the interpreter's exit handlers, whose
    ``jax.distributed`` shutdown barrier would wait for the dead peer and then abort the
    process. Any other exception returns (the caller re-raises it)."""
    import jax

    if jax.process_count() < 2 or not _COLLECTIVE_FAILURE.search(str(exc)):
        return
    first = str(exc).strip().splitlines()[0][:200] if str(exc).strip() else type(exc).__name__
    print(
        f"jaxrl: error: process {jax.process_index()} of {jax.process_count()}: a collective "
        f"failed ({first}); another process has probably died. Exiting; resume with "
        "--resume once all processes can run again",
        file=stream or sys.stderr,
        flush=True,
    )
    sys.stdout.flush()
    os._exit(EXIT_PEER_LOST)


def barrier(name: str) -> None:
    """Wait until every process reaches ``name``."""
    from jax.experimental import multihost_utils

    multihost_utils.sync_global_devices(name)


__all__ = ["EXIT_PEER_LOST", "Watchdog", "barrier", "exit_if_peer_lost", "initialize", "wanted"]
