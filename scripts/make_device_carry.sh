#!/usr/bin/env bash
# Fills .device-carry (git-ignored) for the device tool; carry `.device-carry` with it.
#   scripts/make_device_carry.sh                     the headers and CMake configs of Eigen, doctest and Google
#                                                    Benchmark's library (≈ 11 MB, in prefix/), which the GPU machine
#                                                    lacks; run scripts/gpu_check.sh there (it builds on the device)
#   scripts/make_device_carry.sh --prebuilt BUILD    the GPU binaries of BUILD (a build made here with RAYSLAM_CUDA=ON
#                                                    and RAYSLAM_GPU_TESTS=ON, for sm_90), every shared library they load (OpenBLAS included:
#                                                    the binaries link it) and the dynamic loader, in bin/ and lib/
#                                                    (≈ 67 MB), packed as .device-carry.tgz (≈ 24 MB; carry that and
#                                                    unpack it first); run scripts/gpu_prebuilt.sh there — no device
#                                                    time goes to compiling
set -euo pipefail
cd "$(dirname "$0")/.."
A=lib/x86_64-linux-gnu
if [ "${1:-}" = "--prebuilt" ]; then
  B=${2:?usage: make_device_carry.sh --prebuilt BUILD_DIR}
  C=.device-carry
  rm -rf "$C/bin" "$C/lib"
  mkdir -p "$C/bin" "$C/lib"
  for t in bench_gpu bench_gpu_ba rayslam-demo test_gpu_foundation_smoke test_gpu_parity test_gpu_bundle test_gpu_system test_cuda_host; do
    f=$(find "$B" -name $t -type f -executable | head -1)
    [ -n "$f" ] || { echo "make_device_carry: $t is not built in $B (the GPU tests need -DRAYSLAM_GPU_TESTS=ON on a machine without a GPU)" >&2; exit 1; }
    cp "$f" "$C/bin/"
  done
  strip "$C/bin/"*
  for b in "$C/bin/"*; do ldd "$b"; done | awk '$3 ~ /^\// {print $3}' | sort -u | while read -r l; do
    case $(basename "$l") in
      # The binaries link OpenBLAS (CHOLMOD's BLAS here) directly: BLAS and LAPACK come from it too.
      libblas.so.3) cp -L /usr/$A/openblas-pthread/libblas.so.3 "$C/lib/" ;;
      liblapack.so.3) cp -L /usr/$A/openblas-pthread/liblapack.so.3 "$C/lib/" ;;
      *) cp -L "$l" "$C/lib/" ;;
    esac
  done
  cp -L /lib64/ld-linux-x86-64.so.2 "$C/lib/"
  cp ../shared/data/trajectories/tum_rgbd/fr1_xyz_groundtruth.txt "$C/"  # the demo's trajectory
  for b in "$C/bin/"*; do  # everything resolves inside the carry (the driver's libcuda is loaded at run time)
    # (a library found outside the carry, e.g. in /lib, would come from the device's newer glibc world there)
    if "$C/lib/ld-linux-x86-64.so.2" --library-path "$C/lib" --list "$b" | grep -v "$C/lib/\|linux-vdso" | grep -q .; then
      echo "make_device_carry: $b loads a library from outside the carry:" >&2
      "$C/lib/ld-linux-x86-64.so.2" --library-path "$C/lib" --list "$b" | grep -v "$C/lib/\|linux-vdso" >&2; exit 1
    fi
  done
  du -sh "$C/bin" "$C/lib"
  tar -czf .device-carry.tgz .device-carry  # the tool carries at most 64 MiB: send this and unpack it there
  du -sh .device-carry.tgz
  exit 0
fi
P=.device-carry/prefix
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
