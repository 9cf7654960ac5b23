#!/bin/sh
# Cases per second of bgsim sweep on the paper truck (docs/performance.md, "Sweeps"):
# tests/bench/sweep/truck_spectral.json (10^4 cases, spectral RMS) and truck_time.json (10^3
# cases, 10 s time-domain runs), on 1 and 2 threads and on 1 and 2 MPI ranks; each pair of
# outputs compared byte for byte. Not a test (minutes, not seconds): run it by hand.
#   tests/bench/sweep_bench.sh [BUILD_DIR] [spectral|time|time_100|all]
# (time_100: the time-domain sweep with 10 seeds instead of 100, for a quick rate; all: spectral
# and time)
set -eu
here=$(cd "$(dirname "$0")" && pwd)
build=${1:-$here/../../build/release}
which=${2:-all}
bgsim=$build/tools/bgsim/bgsim
bgsim_mpi=$build/tools/bgsim/bgsim-mpi
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
run() {  # name file jobs command...  (one thread a rank under MPI: --jobs counts only alone)
  name=$1; file=$2; jobs=$3; shift 3
  "$@" sweep "$file" -o "$out/$name" --jobs "$jobs" --no-plots --no-progress | tee "$out/$name.log"
}
sweeps=$which
[ "$which" = all ] && sweeps="spectral time"
for s in $sweeps; do
  f=$here/sweep/truck_$s.json
  run "$s-t1" "$f" 1 "$bgsim"
  run "$s-t2" "$f" 2 "$bgsim"
  if [ -x "$bgsim_mpi" ]; then
    run "$s-r1" "$f" 1 mpirun -n 1 --allow-run-as-root "$bgsim_mpi"
    run "$s-r2" "$f" 1 mpirun -n 2 --oversubscribe --allow-run-as-root "$bgsim_mpi"
  fi
  for other in "$out/$s"-t2 "$out/$s"-r1 "$out/$s"-r2; do
    [ -d "$other" ] || continue
    cmp "$out/$s-t1/table.csv" "$other/table.csv" && echo "same table: $s-t1 and $(basename "$other")"
  done
done
