#!/usr/bin/env bash
# Runs every fuzz target for a given time each, from the asan build (built if needed), and prints
# one line per target: executions, executions per second (of the clock, and of the CPU time it
# had), coverage (cov: edges, ft: features), corpus size, and what it found. The targets, their
# dictionaries, seeds and libFuzzer options are those of tests/fuzz/targets.txt, as ctest's short
# runs use them.
#
#   tools/fuzz.sh [SECONDS] [TARGET...] [-- LIBFUZZER_OPTION...]
#
#   SECONDS  per target (default 60)
#   TARGET   parser_fuzz, sim_fuzz, ... (default: every target)
#   after --, options for libFuzzer that override the list's (-max_len=8192, -fork=2, ...)
#
# Corpora are kept between runs in build/fuzz-corpus/<target> (seeded from the source tree each
# run); crashes, leaks, timeouts, out-of-memory inputs and units slower than a second are saved in
# build/fuzz-crashes/<target>/ and named; the full log is build/fuzz-logs/<target>.log. A run
# goes on past a crash, so it spends its whole time. Exit status 1 when anything was found. BONDGRAPH_FUZZ_BUILD names another build folder (default build/asan),
# configured with the asan preset if it is not yet.
set -euo pipefail
cd "$(dirname "$0")/.."

seconds=60
if [[ $# -gt 0 && $1 =~ ^[0-9]+$ ]]; then
  seconds=$1
  shift
fi
wanted=()
while [[ $# -gt 0 && $1 != -- ]]; do
  wanted+=("$1")
  shift
done
[[ $# -gt 0 ]] && shift  # the --
extra=("$@")

list=tests/fuzz/targets.txt
read -ra options <<<"$(sed -n 's/^options[[:space:]]\+//p' "$list")"
targets=()
declare -A dicts seeds
while read -r target dict folders; do
  [[ $target =~ ^[a-z_]+_fuzz$ ]] || continue
  targets+=("$target")
  dicts[$target]=$dict
  seeds[$target]=$folders
done <"$list"
if [[ ${#wanted[@]} -gt 0 ]]; then
  for t in "${wanted[@]}"; do
    [[ -n ${dicts[$t]+set} ]] || { echo "fuzz.sh: no target '$t'; targets: ${targets[*]}" >&2; exit 2; }
  done
  targets=("${wanted[@]}")
fi

build=${BONDGRAPH_FUZZ_BUILD:-build/asan}
if [[ ! -f $build/CMakeCache.txt ]]; then
  cmake --preset asan -B "$build" >/dev/null
fi
cmake --build "$build" --target "${targets[@]}"

found_any=0
for target in "${targets[@]}"; do
  corpus=build/fuzz-corpus/$target
  crashes=build/fuzz-crashes/$target
  log=build/fuzz-logs/$target.log
  mkdir -p "$corpus" "$crashes" "$(dirname "$log")"
  : >"$log"
  before=$(ls "$crashes")
  read -ra folders <<<"${seeds[$target]}"
  # libFuzzer stops at the first crash; it is started again on the corpus it kept until the time
  # is spent. (Its fork mode goes on by itself, but each of its jobs first runs its share of the
  # corpus again: the parser made 55 executions a second in 5 minutes so, 87 this way.) At most
  # 20 starts, so that an input that crashes at once cannot take the whole time.
  # Each start's CPU time (user and system) is kept too: on a loaded machine the rate per second
  # of CPU is the target's own, the rate per second of the clock is what the machine left it.
  start=$SECONDS starts=0 cpu_log=$log.cpu
  : >"$cpu_log"
  while ((SECONDS - start < seconds - 2 && starts < 20)); do
    starts=$((starts + 1))
    TIMEFORMAT='%3U %3S'
    { time "$build/tests/fuzz/$target" -max_total_time=$((seconds - (SECONDS - start))) \
      -report_slow_units=1 -print_final_stats=1 "${options[@]}" \
      -dict="tests/fuzz/${dicts[$target]}" -artifact_prefix="$crashes/" "${extra[@]}" \
      "$corpus" "${folders[@]}" >>"$log" 2>&1; } 2>>"$cpu_log" && break
  done
  elapsed=$((SECONDS - start))
  cpu=$(awk '{t += $1 + $2} END {printf "%d", t + 0.5}' "$cpu_log")
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | awk '{n += $1} END {print n + 0}')
  # The last progress line: #1234 NEW cov: 5678 ft: 9012 corp: 345/67Kb ...
  last=$(grep -E '^#[0-9]+[[:space:]]+[A-Z]+[[:space:]]+cov: ' "$log" | tail -n 1 || true)
  field() {
    local v
    v=$(sed -nE "s/.* $1: ([0-9]+).*/\1/p" <<<"$last")
    echo "${v:-0}"
  }
  new=$(comm -13 <(echo "$before") <(ls "$crashes") | sed '/^$/d' || true)
  count() { grep -c "^$1-" <<<"$new" || true; }
  printf '%-12s execs %9d  exec/s %5d  cpu %5d s  exec/cpu-s %5d  cov %6d  ft %7d  corpus %5d  crashes %d  leaks %d  timeouts %d  ooms %d  slow %d\n' \
    "$target" "$execs" $((execs / (elapsed > 0 ? elapsed : 1))) "$cpu" \
    $((execs / (cpu > 0 ? cpu : 1))) "$(field cov)" "$(field ft)" \
    "$(field corp)" "$(count crash)" "$(count leak)" "$(count timeout)" "$(count oom)" \
    "$(count slow-unit)"
  if [[ -n $new ]]; then
    found_any=1
    while read -r f; do echo "  found: $crashes/$f"; done <<<"$new"
  fi
done
exit "$found_any"
