#!/usr/bin/env bash
# The soak's memory check on an rss.csv of plant/benches/soak.sh; exit 1 if memory
# grew beyond what the recording explains (see soak.sh).
set -euo pipefail
awk -F, 'NR > 1 && $4 == 64 && $1 >= 60 { n++; p[n] = $2; r[n] = $3; v[n] = $6; b[n] = $8 }
    END {
        q = int(n / 4); if (q < 2) { print "too few samples"; exit 1 }
        for (i = 1; i <= q; i++) { p1 += p[i]; r1 += r[i]; v1 += v[i]; b1 += b[i] }
        for (i = n - q + 1; i <= n; i++) { p2 += p[i]; r2 += r[i]; v2 += v[i]; b2 += b[i] }
        p1 /= q; p2 /= q; r1 /= q; r2 /= q; v1 /= q; v2 /= q; b1 /= q; b2 /= q
        written_mb = (b2 - b1) / 1e6
        printf "%d samples while all 64 vehicles ran; first quarter -> last quarter (kB):\n", n
        printf "  plant %.0f -> %.0f (+%.0f; %.1f kB per MB of the %.0f MB of recording written between)\n", p1, p2, p2 - p1, (p2 - p1) / written_mb, written_mb
        printf "  rsu %.0f -> %.0f, largest vehicle %.0f -> %.0f\n", r1, r2, v1, v2
        bad = 0
        if (r2 > r1 * 1.05 + 1024) { print "FAIL: the RSU grew"; bad = 1 }
        if (v2 > v1 * 1.05 + 1024) { print "FAIL: a vehicle grew"; bad = 1 }
        if (p2 - p1 > 10 * written_mb) { print "FAIL: the plant grew beyond its chunk index"; bad = 1 }
        if (!bad) print "memory flat: OK"
        exit bad
    }' "$1"
