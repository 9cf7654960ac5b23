#!/usr/bin/env bash
# The source coverage that the fuzz corpora reach: every target built with clang's source-based
# coverage (-fprofile-instr-generate -fcoverage-mapping, no sanitizers) in build/coverage, run
# once over its whole corpus (build/fuzz-corpus/<target>, as tools/fuzz.sh keeps it, and the
# seeds of tests/fuzz/targets.txt), the profiles merged, and llvm-cov's report printed: line and
# function coverage of libbondgraph/src and parser/src, each directory and in all, then the
# library files with the fewest lines covered. The merged profile and the full per-file report
# are kept in build/coverage/fuzz-profile/ (coverage.profdata, report.txt); an HTML view is
#   llvm-cov-14 show -format=html -instr-profile=build/coverage/fuzz-profile/coverage.profdata \
#     build/coverage/tests/fuzz/parser_fuzz -object ... -output-dir=DIR
#
#   tools/fuzz_coverage.sh [TARGET...]       (default: every target)
#
# BONDGRAPH_COVERAGE_BUILD names another build folder; LLVM_SUFFIX the tools' suffix (-14).
set -euo pipefail
cd "$(dirname "$0")/.."

suffix=${LLVM_SUFFIX:--14}
profdata=llvm-profdata$suffix cov=llvm-cov$suffix
for tool in "clang++$suffix" "$profdata" "$cov"; do
  command -v "$tool" >/dev/null || { echo "fuzz_coverage.sh: $tool not found (Debian: llvm-14)" >&2; exit 2; }
done

list=tests/fuzz/targets.txt
targets=()
declare -A seeds
while read -r target _dict folders; do
  [[ $target =~ ^[a-z_]+_fuzz$ ]] || continue
  targets+=("$target")
  seeds[$target]=$folders
done <"$list"
[[ $# -gt 0 ]] && targets=("$@")

build=${BONDGRAPH_COVERAGE_BUILD:-build/coverage}
if [[ ! -f $build/CMakeCache.txt ]]; then
  # -O1: the corpora run several times faster than at -O0, and the counts are the same.
  flags="-O1 -g0 -DNDEBUG -fprofile-instr-generate -fcoverage-mapping"
  cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=None -DCMAKE_CXX_COMPILER="clang++$suffix" \
    -DCMAKE_CXX_FLAGS="$flags" -DCMAKE_EXE_LINKER_FLAGS="-fprofile-instr-generate" \
    -DBONDGRAPH_FUZZ=ON -DBONDGRAPH_SANITIZE=OFF -DBONDGRAPH_WERROR=OFF -DCMAKE_UNITY_BUILD=ON \
    -DBONDGRAPH_BUILD_BENCHMARKS=OFF -DBONDGRAPH_MPI=OFF >/dev/null
fi
cmake --build "$build" --target "${targets[@]}"

# The profiles of the targets named are made again; those of the others, from an earlier run,
# are kept and reported with them.
out=$build/fuzz-profile
mkdir -p "$out/raw"
for target in "${targets[@]}"; do
  rm -f "$out/raw/$target"-*.profraw
  exe=$build/tests/fuzz/$target
  read -ra folders <<<"${seeds[$target]}"
  corpus=build/fuzz-corpus/$target
  mkdir -p "$corpus"
  # -runs=0: each input of the folders once, no mutation; a crash stops the replay, so the
  # inputs found by fuzz.sh that crash are not in the corpus (they are in build/fuzz-crashes).
  LLVM_PROFILE_FILE="$out/raw/$target-%p.profraw" "$exe" -runs=0 -max_len=4096 -timeout=60 \
    -rss_limit_mb=4096 "$corpus" "${folders[@]}" >"$out/$target.log" 2>&1 ||
    echo "fuzz_coverage.sh: $target stopped early (see $out/$target.log)" >&2
  echo "$target: $(ls "$corpus" | wc -l) corpus files, $(grep -oE 'cov: [0-9]+ ft: [0-9]+' "$out/$target.log" | tail -n 1)"
done
objects=()
for exe in "$build"/tests/fuzz/*_fuzz; do
  compgen -G "$out/raw/$(basename "$exe")-*.profraw" >/dev/null && objects+=(-object "$exe")
done
"$profdata" merge -sparse "$out"/raw/*.profraw -o "$out/coverage.profdata"

report() {
  "$cov" report -instr-profile="$out/coverage.profdata" "${objects[@]:1}" "$@"
}
report --ignore-filename-regex='(/tests/|^/usr/|/build/)' >"$out/report.txt"
echo
# One line per directory and in all: lines covered/total, functions covered/total.
awk -v root="$PWD/" '
  $1 ~ /\.(cpp|hpp)$/ {
    f = $1; sub(root, "", f); n = split(f, p, "/"); d = p[1] "/" p[2]
    # Columns: Regions Missed Cover Functions Missed Executed Lines Missed Cover ...
    fn[d] += $5; fm[d] += $6; ln[d] += $8; lm[d] += $9
    FN += $5; FM += $6; LN += $8; LM += $9
  }
  END {
    printf "%-18s %22s %22s\n", "", "lines", "functions"
    for (d in ln) printf "%-18s %8d/%-7d %5.1f%% %8d/%-7d %5.1f%%\n", d, ln[d] - lm[d], ln[d],
      100 * (ln[d] - lm[d]) / ln[d], fn[d] - fm[d], fn[d], 100 * (fn[d] - fm[d]) / fn[d]
    printf "%-18s %8d/%-7d %5.1f%% %8d/%-7d %5.1f%%\n", "all", LN - LM, LN, 100 * (LN - LM) / LN,
      FN - FM, FN, 100 * (FN - FM) / FN
  }' "$out/report.txt" | sort
echo
echo "Least covered files (lines missed, of lines; line coverage):"
awk -v root="$PWD/" '$1 ~ /\.(cpp|hpp)$/ && $8 > 0 { f = $1; sub(root, "", f);
  printf "%6d of %6d  %6s  %s\n", $9, $8, $10, f }' "$out/report.txt" | sort -rn | head -n 15
