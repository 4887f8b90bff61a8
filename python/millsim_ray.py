"""The Ray engine of `millsim sweep --engine ray`: the sweep's worker protocol on stdin and
stdout (a task per JSON line in, a `MILLSIM-RESULT {json}` line out per finished task), each
task run as a Ray task that calls the Python package (`millsim._native.run_task`, the very
function a local worker runs). Started by the millsim binary; not meant to be run by hand.

--address joins a running cluster (`ray.init(address=...)`); without it a local Ray starts
with --jobs CPUs and no dashboard. Every task asks for one CPU, so Ray runs --jobs at once.
A SIGINT (forwarded by the parent on Ctrl-C) cancels what is queued; the parent records only
the results it got.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading

RESULT_PREFIX = "MILLSIM-RESULT "
# How long ray.init may take to join or start a cluster before the driver gives up.
CONNECT_TIMEOUT_S = 60.0


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--address", default=None)
    args = parser.parse_args()
    try:
        import ray
    except ImportError:
        print("millsim_ray: Ray is not installed: run python/setup.sh --ray", file=sys.stderr)
        return 2
    # The tasks run in Ray's worker processes, started from this interpreter (the venv);
    # OpenBLAS's spinning threads would take the cores from the runs (see src/run/signals.rs).
    env = {"OPENBLAS_NUM_THREADS": "1"}
    where = f"join the Ray cluster at {args.address!r}" if args.address else "start a local Ray"
    # Ray retries an address that does not answer for minutes, in silence: give up sooner.
    connected = threading.Event()

    def give_up() -> None:
        if not connected.wait(CONNECT_TIMEOUT_S):
            print(f"millsim_ray: cannot {where}: no answer within {CONNECT_TIMEOUT_S:.0f} s "
                  "(is the address right? `.venv/bin/ray status` on the head node prints it)",
                  file=sys.stderr, flush=True)
            os._exit(1)

    threading.Thread(target=give_up, daemon=True).start()
    try:
        if args.address:
            ray.init(address=args.address, runtime_env={"env_vars": env}, log_to_driver=False)
        else:
            ray.init(num_cpus=args.jobs, include_dashboard=False,
                     runtime_env={"env_vars": env}, log_to_driver=False)
    except Exception as error:  # one line for the parent's error, not a traceback
        first = str(error).splitlines()[0] if str(error) else ""
        fix = " (start one with `.venv/bin/ray start --head`)" if args.address else ""
        print(f"millsim_ray: cannot {where}: {type(error).__name__}: {first}{fix}",
              file=sys.stderr, flush=True)
        return 1
    connected.set()

    @ray.remote(num_cpus=1, max_retries=0)
    def run_task(task: str) -> str:
        import millsim._native

        return millsim._native.run_task(task)

    pending: dict = {}
    lock = threading.Lock()
    done_reading = threading.Event()
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())

    def read() -> None:
        for line in sys.stdin:
            if line.strip():
                task = json.loads(line)
                ref = run_task.remote(line.strip())
                with lock:
                    pending[ref] = task["id"]
        done_reading.set()

    threading.Thread(target=read, daemon=True).start()
    while True:
        with lock:
            refs = list(pending)
        if stop.is_set():
            for ref in refs:
                ray.cancel(ref, force=True)
            break
        if not refs:
            if done_reading.is_set():
                break
            done_reading.wait(0.05)
            continue
        ready, _ = ray.wait(refs, num_returns=1, timeout=0.2)
        for ref in ready:
            with lock:
                task_id = pending.pop(ref)
            try:
                text = ray.get(ref)
            except Exception as error:  # a task that died: a row, the sweep goes on
                text = json.dumps({"id": task_id, "outcome": "crashed",
                                   "message": f"the Ray task failed: {error}".splitlines()[0]})
            sys.stdout.write(RESULT_PREFIX + text + "\n")
            sys.stdout.flush()
    ray.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
