#!/usr/bin/env bash
# Builds .device-carry/prefix (≈ 11 MB, git-ignored) from this machine's Debian packages: the headers and CMake
# configs of Eigen and doctest and Google Benchmark's library, which the GPU machine lacks. Carry `.device-carry`
# with the device tool and run scripts/gpu_check.sh there (it finds the prefix and sets LD_LIBRARY_PATH).
set -euo pipefail
cd "$(dirname "$0")/.."
P=.device-carry/prefix
A=lib/x86_64-linux-gnu
rm -rf "$P"
mkdir -p "$P/include" "$P/share" "$P/lib/cmake" "$P/$A/cmake"
cp -r /usr/include/eigen3 "$P/include/"
cp -r /usr/share/eigen3 "$P/share/"                      # Eigen3Config.cmake (relocatable)
cp -r /usr/include/doctest "$P/include/"
cp -r /usr/lib/cmake/doctest "$P/lib/cmake/"
cp -r /usr/include/benchmark "$P/include/"
cp -r /usr/$A/cmake/benchmark "$P/$A/cmake/"
cp -a /usr/$A/libbenchmark.so* /usr/$A/libbenchmark_main.a "$P/$A/"
du -sh .device-carry
