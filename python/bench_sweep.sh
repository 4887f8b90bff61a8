#!/usr/bin/env bash
# Scaling figures of `millsim sweep` (figures, not a test): the same sweep of 1 s runs without
# logs on 1 and 2 local workers and on a local Ray with 2 CPUs, each on a fresh --out; prints
# points per minute and the peak resident memory of one worker process (sampled every 0.1 s).
#
#   python/bench_sweep.sh [POINTS]     (default 20 points x 2 controllers = 40 runs)
set -euo pipefail
cd "$(dirname "$0")/.."
points="${1:-20}"
bin=target/release/millsim
[ -x "$bin" ] || cargo build --release
dir="$(mktemp -d /tmp/millsim-bench-sweep.XXXXXX)"
trap 'rm -rf "$dir"' EXIT
list="$(seq -s, 1 "$points")"
cat >"$dir/spec.toml" <<SPEC
[sweep]
name = "bench"
scenario = "$PWD/models/paper_scenario.toml"
controllers = ["idpd", "idpd-hc"]
[set]
timing.duration_s = 1.0
[grid]
# Every point computes: the control period only changes when U is recomputed.
timing.control_period_steps = [$list]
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
printf '%-22s %8s %10s %14s %16s\n' engine runs wall_s runs_per_min worker_peak_MB
for case in "local 1" "local 2" "ray 2"; do
    set -- $case
    out="$dir/out-$1-$2"
    done_flag="$dir/done-$1-$2"
    pattern="sweep-worker"
    [ "$1" = ray ] && pattern="ray::"
    peak_rss "$pattern" "$done_flag" >"$dir/rss-$1-$2" &
    start=$(date +%s.%N)
    "$bin" sweep "$dir/spec.toml" --engine "$1" --jobs "$2" --out "$out" >/dev/null 2>&1
    end=$(date +%s.%N)
    touch "$done_flag"
    wait
    wall=$(echo "$end - $start" | bc -l)
    printf '%-22s %8d %10.2f %14.1f %16.1f\n' "$1 --jobs $2" "$runs" "$wall" \
        "$(echo "60 * $runs / $wall" | bc -l)" "$(echo "$(cat "$dir/rss-$1-$2") / 1024" | bc -l)"
done
