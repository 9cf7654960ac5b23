#!/usr/bin/env bash
# Installs the Debian 12 packages that building and testing libbondgraph needs, and nothing else.
# Idempotent: when every package is already installed it prints one line and changes nothing.
set -euo pipefail

packages=(
  # toolchain: g++ for the Release build, clang for the sanitized one
  g++ make cmake ninja-build clang libclang-rt-14-dev
  # llvm-profdata-14 and llvm-cov-14, for the fuzz corpora's coverage (tools/fuzz_coverage.sh)
  llvm-14
  # the design card's libraries
  libeigen3-dev libboost-graph-dev tao-pegtl-dev libsundials-dev nlohmann-json3-dev doctest-dev
  # diagrams and benchmarks
  graphviz gnuplot-nox libbenchmark-dev
  # bgsim's command line, declared on CLI11 (header-only; tools/bgsim/cli.cpp), and its man
  # page, generated from the help those declarations make
  libcli11-dev help2man
  # the Python module (tools/python): pybind11, NumPy and the headers of Debian's python3
  pybind11-dev python3-dev python3-numpy
  # bgsim-mpi: `bgsim sweep` over the ranks of mpirun (libsundials-dev pulls it in already;
  # named so that a machine without it gets it); openmpi-bin is mpirun
  libopenmpi-dev openmpi-bin
)

missing=()
for p in "${packages[@]}"; do
  status=$(dpkg-query -W -f='${Status}' "$p" 2>/dev/null || true)
  [[ "$status" == "install ok installed" ]] || missing+=("$p")
done

if [[ ${#missing[@]} -eq 0 ]]; then
  echo "setup: all ${#packages[@]} packages present"
  exit 0
fi

echo "setup: installing ${missing[*]}"
sudo=()
if [[ $(id -u) -ne 0 ]]; then
  command -v sudo >/dev/null || { echo "setup: need root or sudo to install: ${missing[*]}" >&2; exit 1; }
  sudo=(sudo)
fi
export DEBIAN_FRONTEND=noninteractive
# A fresh machine has no package lists; refresh them when they are missing or a day old.
if [[ -z $(find /var/lib/apt/lists -maxdepth 1 -name '*Packages*' -mtime -1 2>/dev/null | head -n 1) ]]; then
  "${sudo[@]}" apt-get update -q
fi
"${sudo[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}"
