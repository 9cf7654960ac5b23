#!/usr/bin/env bash
# The project's two entry points (see README.md):
#   tools/build.sh run    install what is missing, build Release, run the main job
#   tools/build.sh test   install what is missing, build and run the whole test suite:
#                         Release (g++) and AddressSanitizer + UndefinedBehaviorSanitizer (clang)
set -euo pipefail
cd "$(dirname "$0")/.."

mode=${1:-}
case "$mode" in
  run | test) ;;
  *) echo "usage: tools/build.sh run|test" >&2; exit 2 ;;
esac

tools/setup.sh

build() {  # configure (once) and build one preset
  cmake --preset "$1" >/dev/null
  cmake --build --preset "$1"
}

if [[ $mode == run ]]; then
  build release
  # The main job: the most complete demonstration that exists so far — the quarter-car model
  # file checked, its causality assigned and its state equations derived.
  build/release/tools/bgsim/bgsim check models/examples/quarter_car.bg
  build/release/tools/bgsim/bgsim equations models/examples/quarter_car.bg
  mkdir -p build/results
  build/release/tools/bgsim/bgsim simulate models/examples/quarter_car.bg -o build/results/quarter_car.csv --stats
  exec build/release/tools/bgsim/bgsim simulate models/examples/quarter_car.bg --summary
fi

build release
ctest --preset release
build asan
ctest --preset asan
