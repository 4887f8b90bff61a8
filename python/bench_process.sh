#!/usr/bin/env bash
# What a lockstep plant step costs as whole processes (figures, not a test): the CPU time of
# every thread (perf's task-clock, or user + system of /usr/bin/time) of `millsim run` against a bare C `mj_step`
# loop (python/bare_step.c) on the same MJCF, per plant step, from the difference of an 8 s
# and a 1 s run (which cancels the start-up: the interpreter, `import mujoco`, the path, the
# outputs). Rounds alternate the cases so that the machine's drift falls on all of them;
# the table shows medians.
#
#   python/bench_process.sh [ROUNDS]   (default 5)
#   python/bench_process.sh --instructions
#
# --instructions counts instructions instead of CPU time (valgrind's callgrind, every thread,
# the difference of a 0.4 s and a 0.2 s run): the same cases without the machine's noise, one
# run each. Instructions are not time (the two codes need not retire as many per cycle), so
# this says where the work is, the timed rounds what it costs.
#
# Cases: `millsim run --controller idpd-hc` with the default log (the writer thread's CPU
# counts), and with --no-log; the bare loop runs the emitted MJCF at the path's start pose,
# at rest and without gravity (the same computations per step as with it, without a fall
# into the joint limits), zero ctrl. Targets (issue 22): no log at most 1.4x the bare step,
# the default log at most 2x.
set -euo pipefail
cd "$(dirname "$0")/.."
instructions=false
if [ "${1:-}" = "--instructions" ]; then
    instructions=true
    command -v valgrind >/dev/null ||
        { echo "bench_process: --instructions needs valgrind (apt-get install valgrind)" >&2; exit 1; }
    shift
fi
rounds="${1:-5}"
case "$rounds" in
    '' | *[!0-9]* | 0) echo "bench_process: ROUNDS must be a whole number above 0, not '$rounds'" >&2; exit 2 ;;
esac
bin=target/release/millsim
python=.venv/bin/python
[ -x "$bin" ] || cargo build --release
[ -x "$python" ] || { echo "bench_process: run python/setup.sh first" >&2; exit 1; }
mujoco_dir="$("$python" -c 'import mujoco, os; print(os.path.dirname(mujoco.__file__))')"
library="$(ls "$mujoco_dir"/libmujoco.so.* | head -n 1)"
dir="$(mktemp -d /tmp/millsim-bench-process.XXXXXX)"
trap 'rm -rf "$dir"' EXIT
cc -O2 -o "$dir/bare_step" python/bare_step.c -I"$mujoco_dir/include" "$library" \
    -Wl,-rpath,"$mujoco_dir"
# The emitted MJCF and the path's start pose q(0), from a run of one step.
q0="$("$python" - "$dir/start" <<'PY'
import sys
import millsim
r = millsim.run(controller="idpd-hc", overrides={"timing.duration_s": 0.0001,
                "timing.transient_s": 0.0}, log=None, out=sys.argv[1])
print(" ".join(repr(float(v)) for v in r.q[0]))
PY
)"
mjcf="$dir/start/table1_milling_robot.xml"
[ -f "$mjcf" ] || { echo "bench_process: no emitted MJCF in $dir/start" >&2; exit 1; }
dt=1e-4
# CPU seconds of the command's process and all its threads and children: perf's task-clock
# (nanosecond counts) where perf is there, else /usr/bin/time's user + system (10 ms steps).
if command -v perf >/dev/null && perf stat -x, -e task-clock true >/dev/null 2>&1; then
    cpu() {
        perf stat -x, -e task-clock -o "$dir/time" "$@" >/dev/null 2>"$dir/stderr" ||
            { cat "$dir/stderr" >&2; exit 1; }
        awk -F, '$3 == "task-clock" || $3 ~ /^task-clock/ {print $1 / 1000}' "$dir/time"
    }
else
    cpu() {
        /usr/bin/time -f '%U %S' -o "$dir/time" "$@" >/dev/null 2>"$dir/stderr" ||
            { cat "$dir/stderr" >&2; exit 1; }
        awk '{print $1 + $2}' "$dir/time"
    }
fi
if $instructions; then
    # Instructions of the whole process, all threads (callgrind runs them one at a time).
    count() {
        valgrind --tool=callgrind --callgrind-out-file=/dev/null "$@" >/dev/null 2>"$dir/stderr" ||
            { cat "$dir/stderr" >&2; exit 1; }
        awk '/Collected :/ {print $NF}' "$dir/stderr"
    }
    echo "instructions per plant step, all threads, (0.4 s run - 0.2 s run) / 2 000 steps (callgrind):"
    printf '%-34s %10s %10s %8s\n' case instr/step x_bare target
    declare -A per_step
    for case in bare nolog log; do
        for seconds in 0.2 0.4; do
            steps=$(awk -v s="$seconds" 'BEGIN {printf "%d", s * 10000 + 0.5}')
            case "$case" in
                bare) n=$(count "$dir/bare_step" "$mjcf" "$dt" "$steps" $q0) ;;
                nolog) n=$(count "$bin" run --controller idpd-hc --no-log \
                    --set timing.duration_s=$seconds --out "$dir/nolog") ;;
                log) n=$(count "$bin" run --controller idpd-hc --set timing.duration_s=$seconds \
                    --out "$dir/log") ;;
            esac
            per_step[$case,$seconds]=$n
        done
        per_step[$case]=$(( (per_step[$case,0.4] - per_step[$case,0.2]) / 2000 ))
    done
    printf '%-34s %10d %10s %8s\n' "bare C mj_step" "${per_step[bare]}" 1 -
    printf '%-34s %10d %10.2f %8s\n' "millsim run --no-log (idpd-hc)" "${per_step[nolog]}" \
        "$(awk -v a="${per_step[nolog]}" -v b="${per_step[bare]}" 'BEGIN {print a / b}')" 1.4
    printf '%-34s %10d %10.2f %8s\n' "millsim run, default log" "${per_step[log]}" \
        "$(awk -v a="${per_step[log]}" -v b="${per_step[bare]}" 'BEGIN {print a / b}')" 2
    exit 0
fi
rows="$dir/rows"
: >"$rows"
for round in $(seq 1 "$rounds"); do
    for seconds in 1 8; do
        steps=$((seconds * 10000))
        bare=$(cpu "$dir/bare_step" "$mjcf" "$dt" "$steps" $q0)
        log=$(cpu "$bin" run --controller idpd-hc --set timing.duration_s=$seconds \
            --out "$dir/log")
        nolog=$(cpu "$bin" run --controller idpd-hc --no-log --set timing.duration_s=$seconds \
            --out "$dir/nolog")
        echo "$round $seconds $bare $log $nolog" >>"$rows"
    done
done
median() { sort -g | awk '{v[NR] = $1} END {print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2}'; }
# Per round: µs per step of each case from (8 s run - 1 s run) / 70 000 steps, and the ratios.
per_round="$dir/per_round"
awk '{k = $1; if ($2 == 1) {b1[k] = $3; l1[k] = $4; n1[k] = $5} else {b8[k] = $3; l8[k] = $4; n8[k] = $5}}
     END {for (k in b1) {b = (b8[k] - b1[k]) / 70000 * 1e6; l = (l8[k] - l1[k]) / 70000 * 1e6;
          n = (n8[k] - n1[k]) / 70000 * 1e6; print k, b, n, l, n / b, l / b}}' "$rows" | sort -n >"$per_round"
echo "CPU of all threads per plant step, (8 s run - 1 s run) / 70 000 steps, $rounds rounds:"
printf '%-34s %10s %10s %8s\n' case us/step x_bare target
bare=$(awk '{print $2}' "$per_round" | median)
printf '%-34s %10.2f %10s %8s\n' "bare C mj_step" "$bare" 1 -
printf '%-34s %10.2f %10.2f %8s\n' "millsim run --no-log (idpd-hc)" \
    "$(awk '{print $3}' "$per_round" | median)" "$(awk '{print $5}' "$per_round" | median)" 1.4
printf '%-34s %10.2f %10.2f %8s\n' "millsim run, default log" \
    "$(awk '{print $4}' "$per_round" | median)" "$(awk '{print $6}' "$per_round" | median)" 2
echo "medians over the rounds (x_bare: the median of each round's ratio); per round:"
echo "(round bare_us no_log_us log_us no_log_x log_x)"
cat "$per_round"
