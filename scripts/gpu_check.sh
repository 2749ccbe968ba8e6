#!/usr/bin/env bash
# Builds the CUDA targets on a GPU machine and runs the GPU tests, compute-sanitizer, the GPU benchmarks and the
# demo under seq and cuda. Dependencies the machine lacks (Eigen, doctest, Google Benchmark) come from
# $RAYSLAM_PREFIX (default .device-carry/prefix, made by scripts/make_device_carry.sh). Results go to ${OUT:-gpu-out}.
#   scripts/gpu_check.sh [build|test|sanitize|bench|demo]...   (default: all)
set -u
cd "$(dirname "$0")/.."
PREFIX=${RAYSLAM_PREFIX:-$PWD/.device-carry/prefix}
OUT=${OUT:-$PWD/gpu-out}
B=build-gpu
mkdir -p "$OUT"
export LD_LIBRARY_PATH="$PREFIX/lib/x86_64-linux-gnu:${LD_LIBRARY_PATH:-}"
steps=("$@")
[ ${#steps[@]} -eq 0 ] && steps=(build test sanitize bench demo)
for s in "${steps[@]}"; do
  case $s in
    build)
      nvidia-smi -L | tee "$OUT/device.txt"
      cmake -S . -B $B -G Ninja -DCMAKE_PREFIX_PATH="$PREFIX" -DCMAKE_CUDA_ARCHITECTURES=90 -DRAYSLAM_CUDA=ON \
        -DRAYSLAM_BUILD_BENCH=ON > "$OUT/configure.log" 2>&1 || { tail -30 "$OUT/configure.log"; exit 1; }
      cmake --build $B -j16 --target ${TARGETS:-test_gpu_foundation_smoke test_gpu_parity test_gpu_system test_cuda_host bench_gpu rayslam-demo} \
        > "$OUT/build.log" 2>&1 || { grep -B2 -A8 error "$OUT/build.log" | head -60; exit 1; }
      echo "build ok" ;;
    test)
      for t in test_gpu_foundation_smoke test_gpu_parity test_gpu_system test_cuda_host; do
        find $B -name $t -type f -executable | head -1 | xargs -I{} sh -c '{} > "$0/$1.log" 2>&1; echo "$1: exit $?"' "$OUT" $t
      done
      grep -h "MESSAGE\|idx equal\|largest\|ATE\|status\|SUCCESS\|FAILED\|test cases" "$OUT"/test_gpu_*.log "$OUT"/test_cuda_host.log | head -60 ;;
    sanitize)
      T=$(find $B -name test_gpu_parity -type f -executable | head -1)
      for tool in memcheck racecheck; do
        # The test case that provokes an out-of-memory error on purpose is left out (memcheck reports API errors).
        compute-sanitizer --tool $tool --error-exitcode 9 "$T" --test-case-exclude="CUDA runtime failures*" \
          > "$OUT/sanitizer_$tool.log" 2>&1
        echo "compute-sanitizer $tool: exit $?"; grep -h "ERROR SUMMARY\|RACECHECK SUMMARY" "$OUT/sanitizer_$tool.log"
      done
      T=$(find $B -name test_cuda_host -type f -executable | head -1)
      compute-sanitizer --tool memcheck --error-exitcode 9 "$T" > "$OUT/sanitizer_memcheck_cuda_host.log" 2>&1
      echo "compute-sanitizer memcheck (cuda_host): exit $?"; grep -h "ERROR SUMMARY" "$OUT/sanitizer_memcheck_cuda_host.log" ;;
    bench)
      $B/bin/bench_gpu --benchmark_min_time=0.3 --benchmark_repetitions=5 --benchmark_report_aggregates_only=true \
        --benchmark_out="$OUT/bench_gpu.json" --benchmark_out_format=json 2>&1 | tee "$OUT/bench_gpu.txt" | grep -v "_mean\|_stddev\|_cv" ;;
    profile)
      # The limiting factor of the kernels that miss their targets (Speed Of Light + memory workload sections).
      for k in match_pixels edge_linearize; do
        ncu --clock-control none --section SpeedOfLight --section MemoryWorkloadAnalysis --section Occupancy \
          -k "regex:$k" -c 1 $B/bin/bench_gpu --benchmark_filter="BM_match_gpu_float/1|BM_backend_linearize_gpu/1" \
          --benchmark_min_time=0.01 > "$OUT/ncu_$k.txt" 2>&1
        echo "ncu $k: exit $?"; grep -E "Throughput|Duration|Achieved Occupancy|Theoretical Occupancy|Registers|Bottleneck|bound" "$OUT/ncu_$k.txt" | head -20
      done ;;
    demo)
      for pol in seq cuda; do
        mkdir -p "$OUT/demo_$pol"
        /usr/bin/time -v $B/bin/rayslam-demo --policy $pol --frames 80 --width 512 --height 384 --out "$OUT/demo_$pol" \
          > "$OUT/demo_$pol/stdout.txt" 2> "$OUT/demo_$pol/stderr.txt"
        echo "demo $pol: exit $?"; cat "$OUT/demo_$pol/report.json"; echo
      done ;;
  esac
done
