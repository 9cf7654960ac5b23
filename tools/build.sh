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
  # A build folder another generator made (the presets chose Ninja later) is made afresh.
  local cache=build/$1/CMakeCache.txt
  if [[ -f $cache ]] && ! grep -q '^CMAKE_GENERATOR:INTERNAL=Ninja$' "$cache"; then
    rm -rf "build/$1"
  fi
  cmake --preset "$1" >/dev/null
  cmake --build --preset "$1"
}

if [[ $mode == run ]]; then
  build release
  # The main job: the paper's flexible-truck study on the built-in default model. The committed
  # model must be what its spec generates; then the sine test, the random-road grid (time domain
  # and spectral), comfort and the damping sweep, into build/results/paper-study/report.md.
  bgsim=build/release/tools/bgsim/bgsim
  "$bgsim" beam models/truck/paper.json -o models/truck/paper.bg --check
  "$bgsim" modes models/truck/paper.bg
  exec "$bgsim" study models/truck/paper-study.json -o build/results/paper-study
fi

build release
ctest --preset release
build asan
ctest --preset asan
