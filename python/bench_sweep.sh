#!/usr/bin/env bash
# Scaling figures of `millsim sweep` (figures, not a test): one sweep of 1 s runs without logs
# (POINTS coefficient scales x idpd, idpd-hc), each case on a fresh --out:
#   local 1 / local 2  the local pool with 1 and 2 worker processes;
#   ray 2              --engine ray, a local Ray with 2 CPUs started (and ended) by the sweep;
#   ray 2 (cluster)    --engine ray --address on a Ray head with 2 CPUs already running
#                      (`ray start --head`, started by this script before and stopped after).
# Printed per case: wall time and runs per minute; the steady rate, from the times the
# points' result.json were written (from the second result of each worker/CPU on, so the
# start-up and each worker's first run are out); the fixed cost, wall minus runs at the
# steady rate (start-up, first imports, shut-down); the overheads against `local 2`; the
# peak resident memory of one worker process (sampled every 0.1 s); the workers' share of
# task time in the closed loop (stepping the plant with the controller), as the sweep prints
# it. Overheads are against `local 2`: of the wall time, and of the steady rate (the
# per-point cost).
#
# Each case runs REPEATS times, the cases interleaved (this machine is shared and its speed
# drifts over minutes), and the table shows medians.
#
#   python/bench_sweep.sh [POINTS [REPEATS]]   (default 100 points x 2 controllers, 3 repeats)
#   CASES="local 2,ray 2" python/bench_sweep.sh 1200 2    (some cases only)
set -euo pipefail
cd "$(dirname "$0")/.."
points="${1:-100}"
repeats="${2:-3}"
bin=target/release/millsim
ray=.venv/bin/ray
[ -x "$bin" ] || cargo build --release
[ -x "$ray" ] || { echo "bench_sweep: Ray is missing: run python/setup.sh --ray" >&2; exit 1; }
dir="$(mktemp -d /tmp/millsim-bench-sweep.XXXXXX)"
cluster=no
cleanup() {
    [ "$cluster" = yes ] && "$ray" stop >/dev/null 2>&1 || true
    rm -rf "$dir"
}
trap cleanup EXIT
export RAY_USAGE_STATS_ENABLED=0
cat >"$dir/spec.toml" <<SPEC
[sweep]
name = "bench"
scenario = "$PWD/models/paper_scenario.toml"
controllers = ["idpd", "idpd-hc"]
[set]
timing.duration_s = 1.0
[grid]
# Every point is a whole 1 s run of the same cost: the controllers' coefficients scaled by
# 0.95 to 1.05 (each completes; a grid of control periods would make the long periods
# diverge within 0.13 s, short runs that are not the sweep this measures).
controller.coefficient_scale = [$(awk -v n="$points" 'BEGIN {
    for (k = 0; k < n; k++) printf "%s%.6f", (k ? ", " : ""), 0.95 + (n > 1 ? 0.1 * k / (n - 1) : 0)
}')]
SPEC
runs=$((points * 2))
peak_rss() { # the largest RSS (kB) of a process matching $1 until the file $2 exists
    local peak=0 rss
    while [ ! -e "$2" ]; do
        for rss in $(ps -eo rss=,args= | grep -E "$1" | grep -v grep | awk '{print $1}'); do
            [ "$rss" -gt "$peak" ] && peak=$rss
        done
        sleep 0.1
    done
    echo "$peak"
}
steady_rate() { # runs per minute between the ($2+1)-th and the last result.json under $1
    find "$1/points" -name result.json -printf '%T@\n' | sort -n |
        awk -v skip="$2" '{t[NR] = $1} END {k = skip + 1; printf "%.1f", 60 * (NR - k) / (t[NR] - t[k])}'
}
# CASES (environment) picks some of them, e.g. CASES="local 2,ray 2"; `local 2` is the
# reference of the overheads and is always run.
IFS=, read -r -a cases <<<"${CASES:-local 1,local 2,ray 2,ray-cluster 2}"
[[ " ${cases[*]} " == *" local 2 "* ]] || cases=("local 2" "${cases[@]}")
rows="$dir/rows.txt"
: >"$rows"
for repeat in $(seq 1 "$repeats"); do
    for case in "${cases[@]}"; do
        set -- $case
        engine=$1 jobs=$2 extra=()
        if [ "$engine" = ray-cluster ]; then
            # Its workers take the environment of `ray start`: single-threaded OpenBLAS, as
            # the local pool's workers and a local Ray's (src/run/signals.rs).
            OPENBLAS_NUM_THREADS=1 "$ray" start --head --num-cpus="$jobs" \
                --include-dashboard=false --disable-usage-stats >"$dir/ray-start.log" 2>&1
            cluster=yes
            engine=ray extra=(--address auto)
        fi
        tag="$1-$2-$repeat"
        out="$dir/out-$tag"
        pattern="sweep-worker"
        [ "$engine" = ray ] && pattern="ray::"
        peak_rss "$pattern" "$dir/done-$tag" >"$dir/rss-$tag" &
        start=$(date +%s.%N)
        "$bin" sweep "$dir/spec.toml" --engine "$engine" --jobs "$jobs" "${extra[@]}" \
            --out "$out" >"$dir/sweep-$tag.log" 2>&1 || { cat "$dir/sweep-$tag.log" >&2; exit 1; }
        end=$(date +%s.%N)
        touch "$dir/done-$tag"
        wait
        if [ "$cluster" = yes ]; then "$ray" stop >/dev/null 2>&1; cluster=no; fi
        wall=$(echo "$end - $start" | bc -l)
        not_completed=$(grep -vc ',completed,' "$out/results.csv" || true)
        [ "$not_completed" -eq 1 ] || {   # the header line
            echo "bench_sweep: $((not_completed - 1)) runs did not complete in $out" >&2
            exit 1
        }
        steady=$(steady_rate "$out" "$jobs")
        # The sweep's own figure: the workers' share of task time in the closed loop.
        loop=$(sed -n 's/^workers: \([0-9.]*\)% of their task time in the closed loop.*/\1/p' \
            "$dir/sweep-$tag.log")
        echo "$1 $2 $repeat $wall $steady $(cat "$dir/rss-$tag") ${loop:-0}" >>"$rows"
        rm -rf "$out"
    done
done
echo "$points points x 2 controllers = $runs runs of 1 s without logs; $repeats repeats, cases interleaved"
printf '%-22s %8s %9s %11s %8s %9s %11s %10s %7s\n' \
    case wall_s runs/min steady/min fixed_s overhead steady_ovh worker_MB loop%
median() { sort -g | awk '{v[NR] = $1} END {print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2}'; }
ref_wall=$(awk '$1 == "local" && $2 == 2 {print $4}' "$rows" | median)
ref_steady=$(awk '$1 == "local" && $2 == 2 {print $5}' "$rows" | median)
for case in "${cases[@]}"; do
    set -- $case
    wall=$(awk -v e="$1" -v j="$2" '$1 == e && $2 == j {print $4}' "$rows" | median)
    steady=$(awk -v e="$1" -v j="$2" '$1 == e && $2 == j {print $5}' "$rows" | median)
    rss=$(awk -v e="$1" -v j="$2" '$1 == e && $2 == j {print $6}' "$rows" | sort -g | tail -1)
    loop=$(awk -v e="$1" -v j="$2" '$1 == e && $2 == j {print $7}' "$rows" | median)
    fixed=$(echo "$wall - 60 * $runs / $steady" | bc -l)
    overhead="-" steady_overhead="-"
    if [ "$1 $2" != "local 2" ] && [ "$1" != local ]; then
        overhead=$(printf '%+.1f%%' "$(echo "100 * ($wall / $ref_wall - 1)" | bc -l)")
        steady_overhead=$(printf '%+.1f%%' "$(echo "100 * ($ref_steady / $steady - 1)" | bc -l)")
    fi
    printf '%-22s %8.2f %9.1f %11.1f %8.2f %9s %11s %10.1f %7.0f\n' "$1 --jobs $2" "$wall" \
        "$(echo "60 * $runs / $wall" | bc -l)" "$steady" "$fixed" "$overhead" \
        "$steady_overhead" "$(echo "$rss / 1024" | bc -l)" "$loop"
done
if grep -q '^local 1 ' "$rows"; then
    one=$(awk '$1 == "local" && $2 == 1 {print $4}' "$rows" | median)
    printf 'local --jobs 2 against --jobs 1: %.2fx the runs per minute (wall), %.2fx (steady)\n' \
        "$(echo "$one / $ref_wall" | bc -l)" \
        "$(echo "$ref_steady / $(awk '$1 == "local" && $2 == 1 {print $5}' "$rows" | median)" | bc -l)"
fi
echo "medians over the repeats; worker_MB: the largest peak RSS of one worker process;"
echo "loop%: the workers' task time in the closed loop (the sweep's 'workers:' line)"
echo "each repeat (case jobs repeat wall_s steady_runs_per_min worker_peak_kB loop_percent):"
cat "$rows"
