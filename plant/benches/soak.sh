#!/usr/bin/env bash
# Soak (Reliability issue, point 7): one hour of sim time with 64 cars on 4 lanes,
# arrivals spread over the hour (2.4-3.1 km between consecutive cars of a lane, so
# about one car per lane per signal cycle reaches the line), Coop-EAD, the urban fault
# plan (range, fading, jitter, loss, bursts, an RSU outage). Every 10 s of wall time
# it samples the resident memory (VmRSS) of the plant, the RSU and every vehicle, and
# at the end it checks the recording (summary and metrics read it whole).
#
#   cargo build --release && bash plant/benches/soak.sh [OUT_DIR]
#
# Writes OUT_DIR/rss.csv and prints a summary; BENCHMARKS.md ("Soak") has the results.
set -euo pipefail
cd "$(dirname "$0")/../.."
out=${1:-/tmp/v2x-soak}
mkdir -p "$out"
plant=target/release/plant
[ -x "$plant" ] || { echo "build first: cargo build --release" >&2; exit 2; }

"$plant" fleet gen --cars 64 --lanes 4 --seed 3 --gap-m 2400,3100 --out "$out/soak64.toml"
"$plant" run "$out/soak64.toml" --policy coop --faults fleets/faults/urban.toml \
    --duration 3600 --quiet --force --out "$out/soak.mcap" >"$out/run.log" 2>&1 &
launcher=$!
start=$(date +%s)

rss_kb() { awk '/^VmRSS:/ {print $2}' "/proc/$1/status" 2>/dev/null || echo 0; }

echo "wall_s,plant_rss_kb,rsu_rss_kb,vehicles,vehicle_min_rss_kb,vehicle_max_rss_kb,vehicle_sum_rss_kb,recording_bytes" >"$out/rss.csv"
while kill -0 "$launcher" 2>/dev/null; do
    now=$(( $(date +%s) - start ))
    p=$(rss_kb "$launcher")
    rsu=0; n=0; vmin=0; vmax=0; vsum=0
    for child in $(pgrep -P "$launcher" || true); do
        cmd=$(tr '\0' ' ' <"/proc/$child/cmdline" 2>/dev/null || true)
        r=$(rss_kb "$child")
        case "$cmd" in
            *rsu*) rsu=$r ;;
            *vehicle*)
                n=$((n + 1)); vsum=$((vsum + r))
                if [ "$vmin" = 0 ] || [ "$r" -lt "$vmin" ]; then vmin=$r; fi
                if [ "$r" -gt "$vmax" ]; then vmax=$r; fi ;;
        esac
    done
    bytes=$(stat -c %s "$out/soak.mcap" 2>/dev/null || echo 0)
    echo "$now,$p,$rsu,$n,$vmin,$vmax,$vsum,$bytes" >>"$out/rss.csv"
    sleep 10
done
set +e
wait "$launcher"
rc=$?
set -e
wall=$(( $(date +%s) - start ))
echo "run exit code $rc after $wall s of wall time"
tail -3 "$out/run.log"
"$plant" inspect summary "$out/soak.mcap"
"$plant" inspect metrics "$out/soak.mcap" | head -40
# Memory flat: compare the first and the last quarter of the samples taken while all
# 64 vehicles run (after the first minute, when every process has its buffers). The
# RSU and the vehicles may not grow by more than 5 % (+ 1 MB); the plant only by the
# MCAP chunk index its writer keeps for the summary (about 4 kB per chunk, 6-7 kB per
# MB of recording here), so by at most 10 kB per MB of recording written between the
# two quarters.
bash plant/benches/soak_check.sh "$out/rss.csv"
exit "$rc"
