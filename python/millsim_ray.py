"""The Ray engine of `millsim sweep --engine ray`: the sweep's worker protocol on stdin and
stdout (a task per JSON line in, a `MILLSIM-RESULT {json}` line out per finished task), each
task run by a Ray actor that calls the Python package (`millsim._native.run_task`, the very
function a local worker runs). Started by the millsim binary; not meant to be run by hand.

--address joins a running cluster (`ray.init(address=...)`); without it a local Ray starts
with --jobs CPUs and no dashboard. One actor per cluster CPU, each asking for one CPU.
A SIGINT (forwarded by the parent on Ctrl-C) kills the actors; the parent records only the
results it got.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import signal
import socket
import sys
import threading

RESULT_PREFIX = "MILLSIM-RESULT "
# How long ray.init may take to join or start a cluster before the driver gives up.
CONNECT_TIMEOUT_S = 60.0
# How long a connection to the address may take to be accepted before it counts as refused.
PROBE_TIMEOUT_S = 5.0
# Calls held by each actor: the one running and the next.
DEPTH = 2


def nothing_listens(address: str) -> str | None:
    """Why a `HOST:PORT` address cannot be a cluster's (nothing accepts a connection there),
    or None. Ray retries such an address for minutes in silence; a refused connection is
    known at once. Other forms (`auto`, `ray://...`) are left to Ray."""
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit() or "/" in address:
        return None
    host = host.removeprefix("[").removesuffix("]")  # an IPv6 literal, `[::1]:6379`
    try:
        with socket.create_connection((host, int(port)), timeout=PROBE_TIMEOUT_S):
            return None
    except OSError as error:
        return f"nothing answers at {address} ({error.strerror or error})"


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
    # numpy's OpenBLAS threads should not take the cores from the runs (src/run/signals.rs):
    # the millsim parent sets OPENBLAS_NUM_THREADS=1, which a local Ray's workers inherit. A
    # running cluster's workers have the environment of its `ray start` (docs/sweep.md). Not a
    # runtime_env: Ray starts a new pool of workers for one, about 0.9 s more per sweep here,
    # and no change of the steady rate was measured.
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
    unreachable = nothing_listens(args.address) if args.address else None
    if unreachable:
        print(f"millsim_ray: cannot {where}: {unreachable} (is the address right? "
              "`.venv/bin/ray status` on the head node prints it)", file=sys.stderr, flush=True)
        return 1
    try:
        if args.address:
            ray.init(address=args.address, log_to_driver=False)
        else:
            ray.init(num_cpus=args.jobs, include_dashboard=False, log_to_driver=False)
    except Exception as error:  # one line for the parent's error, not a traceback
        first = str(error).splitlines()[0] if str(error) else ""
        fix = " (start one with `.venv/bin/ray start --head`)" if args.address else ""
        print(f"millsim_ray: cannot {where}: {type(error).__name__}: {first}{fix}",
              file=sys.stderr, flush=True)
        return 1
    connected.set()

    # One actor per cluster CPU, each a worker process that keeps its interpreter, mujoco and
    # millsim imported, as a local worker does. Each holds up to DEPTH calls: an actor runs its
    # calls in order, so its next run is already there when one ends (plain tasks waited for a
    # round trip through this driver between runs: 7-9% per run here, measured on a sweep
    # half of whose runs diverged early, not again on whole runs).
    # No task events: Ray would record each call's life for its dashboard and state API, which
    # cost about 7% of the sweep's wall time here (200 runs of 1 s, measured three times).
    @ray.remote(num_cpus=1, max_restarts=-1, max_task_retries=0, enable_task_events=False)
    class Runner:
        def run(self, task: str) -> str:
            import millsim._native

            return millsim._native.run_task(task)

    cpus = max(1, int(ray.cluster_resources().get("CPU", args.jobs)))
    actors = [Runner.remote() for _ in range(cpus)]
    # Per actor, its calls in the order they were made: (ref, task line).
    calls: list = [collections.deque() for _ in actors]
    owner: dict = {}  # ref -> actor index
    # Calls queued behind a run that crashed its actor: they never ran, they go again.
    lost: set = set()
    queued: collections.deque = collections.deque()
    arrived = threading.Condition()
    done_reading = threading.Event()
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())

    def read() -> None:
        for line in sys.stdin:
            if line.strip():
                with arrived:
                    queued.append(line.strip())
                    arrived.notify()
        with arrived:
            done_reading.set()
            arrived.notify()

    def answer(text: str) -> None:
        sys.stdout.write(RESULT_PREFIX + text + "\n")
        sys.stdout.flush()

    threading.Thread(target=read, daemon=True).start()
    while True:
        with arrived:
            for k, actor in enumerate(actors):
                while len(calls[k]) < DEPTH and queued:
                    line = queued.popleft()
                    ref = actor.run.remote(line)
                    calls[k].append((ref, line))
                    owner[ref] = k
            if stop.is_set():
                break
            if not owner:
                if done_reading.is_set():
                    break
                arrived.wait(0.05)
                continue
        ready, _ = ray.wait(list(owner), num_returns=1, timeout=0.2)
        for ref in ready:
            k = owner.pop(ref)
            line = next(line for r, line in calls[k] if r == ref)
            calls[k] = collections.deque((r, t) for r, t in calls[k] if r != ref)
            try:
                answer(ray.get(ref))
            except Exception as error:
                if ref in lost:
                    lost.discard(ref)
                    with arrived:
                        queued.appendleft(line)
                    continue
                # A run that raised, or whose actor died during it (it was the actor's oldest
                # call): a row, the sweep goes on. Ray restarts a dead actor; the calls that
                # were queued behind the run go again.
                died = isinstance(error, ray.exceptions.RayActorError)
                if died:
                    lost.update(r for r, _ in calls[k])
                what = "the Ray actor died during this run" if died else "the Ray call failed"
                answer(json.dumps({"id": json.loads(line)["id"], "outcome": "crashed",
                                   "message": f"{what}: {error}".splitlines()[0]}))
    for actor in actors:
        ray.kill(actor)
    ray.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
