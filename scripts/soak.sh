#!/usr/bin/env bash
# Soak: stereoispd at full rate on the sample recording (looped) for MINUTES, its resident
# memory, open files and threads sampled every 10 s (results/soak.csv), then stopped with
# SIGTERM. Checks that memory, files and threads stay flat (within 1 % of the level after the
# first minute's warm-up, and +/- 0 files and threads) and that every pair is accounted for:
# acquired = published + dropped + failed, exactly.
# The warm-up stops the subscriber for 15 s (SIGSTOP), so that the publisher's queue reaches
# its high-water mark (--hwm messages) before the baseline: the heap keeps what it has once
# held (common/allocator.h), so a subscriber that lags for the first time an hour in would
# otherwise read as growth (NOTES.md, session 9: +4.2 MB at the first stall, +0.1 MB at the
# second, nothing at the third).
# usage: scripts/soak.sh MINUTES [extra stereoispd options]
set -euo pipefail
cd "$(dirname "$0")/.."
minutes="${1:?usage: scripts/soak.sh MINUTES [options]}"
shift
build="${STEREOISP_BUILD_DIR:-build}"
work="$(mktemp -d)"
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$work"' EXIT
mkdir -p results
# Written outside the worktree while it runs (a checkout or stash meanwhile would replace the
# file under the running soak), copied to results/soak.csv at the end.
csv="$work/soak.csv"
"$build/daemon/stereoispd" --source replay:data/sample/artl_p100.sisp --loop --rate max \
  --publish "ipc://$work/frames.ipc" --control "ipc://$work/control.ipc" "$@" 2>"$work/daemon.log" &
daemon=$!
# A subscriber the whole time, as in service.
"$build/tools/stereoisp" sub "ipc://$work/frames.ipc" --timeout 30 >"$work/sub.log" 2>&1 &
subscriber=$!
echo "seconds,rss_kb,fds,threads,published" >"$csv"
end=$((SECONDS + minutes * 60))
start=$SECONDS
sleep 20
kill -STOP "$subscriber"
sleep 15
kill -CONT "$subscriber"
while [ $SECONDS -lt $end ]; do
  sleep 10
  rss=$(awk '/VmRSS/ {print $2}' "/proc/$daemon/status")
  fds=$(ls "/proc/$daemon/fd" | wc -l)
  threads=$(awk '/Threads/ {print $2}' "/proc/$daemon/status")
  published=$("$build/tools/stereoisp" ctl "ipc://$work/control.ipc" status | sed -n 's/.* \([0-9]*\) published.*/\1/p')
  echo "$((SECONDS - start)),$rss,$fds,$threads,$published" | tee -a "$csv"
done
kill -TERM "$daemon"
wait "$daemon"
line=$(grep "pairs in" "$work/daemon.log" | tail -1)
echo "final: ${line#*] }"
published=$(echo "$line" | sed -n 's/.*\] \([0-9]*\) pairs in.*/\1/p')
acquired=$(echo "$line" | sed -n 's/.* \([0-9]*\) acquired.*/\1/p')
dropped=$(echo "$line" | sed -n 's/.* \([0-9]*\) dropped.*/\1/p')
failed=$(echo "$line" | sed -n 's/.* \([0-9]*\) failed.*/\1/p')
awk -F, -v a="$acquired" -v p="$published" -v d="$dropped" -v f="$failed" '
  NR > 1 && $1 > 60 { if (!base) { base = $2; fds = $3; threads = $4 } last = $2; lastfds = $3; lastthreads = $4; n++ }
  END {
    growth = base ? 100 * (last - base) / base : 0
    printf "soak: RSS %d kB after warm-up, %d kB at the end (%+.2f %%); fds %d -> %d; threads %d -> %d\n", base, last, growth, fds, lastfds, threads, lastthreads
    printf "soak: acquired %d = published %d + dropped %d + failed %d: %s\n", a, p, d, f, (a == p + d + f) ? "exact" : "MISMATCH"
    ok = n >= 2 && growth <= 1.0 && growth >= -1.0 && fds == lastfds && threads == lastthreads && a == p + d + f
    exit ok ? 0 : 1
  }' "$csv" && status=0 || status=$?
cp "$csv" results/soak.csv
exit "$status"
