#!/usr/bin/env bash
# Runs GPU binaries built on the development machine (scripts/make_device_carry.sh --prebuilt BUILD_DIR copies them,
# with every shared library they load and the dynamic loader, into .device-carry), so a short device lease is spent
# running rather than compiling. Steps in priority order; each step's logs reach ${OUT:-gpu-out}/logs.tgz as soon as it ends.
#   scripts/gpu_prebuilt.sh [test|bench|demo|sanitize|profile|timeline]...
# The carry (≈ 67 MB with OpenBLAS) exceeds the device tool's 64 MiB: send it packed, `tar -czf .device-carry.tgz
# .device-carry` (≈ 24 MB), carry .device-carry.tgz and unpack it first (`tar -xzf .device-carry.tgz && ...`).   (default: test bench demo sanitize)
set -u
cd "$(dirname "$0")/.."
C=$PWD/.device-carry
DEST=${OUT:-$PWD/gpu-out}
OUT=/tmp/gpu-logs                   # logs here; after each step all of them go to $DEST/logs.tgz (one file back)
mkdir -p "$OUT" "$DEST"
ms() { echo $(( ($(date +%s%N) - $1) / 1000000 )); }
# The driver's libcuda comes from the device; everything else from the carried libraries, through the carried loader.
drv=$(ldconfig -p | awk '/libcuda\.so\.1/ {print $NF; exit}')
LP="$C/lib${drv:+:$(dirname "$drv")}:/usr/local/nvidia/lib64"
run() { "$C/lib/ld-linux-x86-64.so.2" --library-path "$LP" "$@"; }
nvidia-smi -L | tee "$OUT/device.txt"
steps=("$@")
[ ${#steps[@]} -eq 0 ] && steps=(test bench demo sanitize)
for s in "${steps[@]}"; do
  case $s in
    test)
      for t in test_gpu_foundation_smoke test_gpu_parity test_cuda_host test_gpu_system; do
        t0=$(date +%s%N)
        run "$C/bin/$t" > "$OUT/$t.log" 2>&1
        echo "$t: exit $? in $(ms $t0) ms"
        grep -h "FAILED\|ERROR\|SKIPPED\|test cases\|assertions" "$OUT/$t.log" | head -12
      done ;;
    bench)
      run "$C/bin/bench_gpu" --benchmark_min_time=0.1 --benchmark_repetitions=3 --benchmark_report_aggregates_only=true \
        --benchmark_out="$OUT/bench_gpu.json" --benchmark_out_format=json > "$OUT/bench_gpu.txt" 2>&1
      echo "bench_gpu: exit $?"; grep -v "_mean\|_stddev\|_cv" "$OUT/bench_gpu.txt" | tail -40 ;;
    demo)
      # cuda, and par for the ratio on the same machine; the seq run (the ATE reference, ≈ 150 s at 512×384) is the
      # same binary on any x86-64 host, so it may run off the device: DEMO_POLICIES="cuda par seq" to run it here too.
      for pol in ${DEMO_POLICIES:-cuda par}; do
        mkdir -p "$OUT/demo_$pol"
        t0=$(date +%s%N)
        run "$C/bin/rayslam-demo" --trajectory "$C/fr1_xyz_groundtruth.txt" --policy $pol --frames 80 --width 512 \
          --height 384 --out "$OUT/demo_$pol" > "$OUT/demo_$pol/stdout.txt" 2> "$OUT/demo_$pol/stderr.txt"
        echo "demo $pol: exit $? in $(ms $t0) ms"; cat "$OUT/demo_$pol/report.json"; echo
      done ;;
    sanitize)
      for tool in memcheck racecheck; do
        compute-sanitizer --tool $tool --error-exitcode 9 "$C/lib/ld-linux-x86-64.so.2" --library-path "$LP" \
          "$C/bin/test_gpu_parity" --test-case-exclude="CUDA runtime failures*" > "$OUT/sanitizer_$tool.log" 2>&1
        echo "compute-sanitizer $tool: exit $?"; grep -h "ERROR SUMMARY\|RACECHECK SUMMARY" "$OUT/sanitizer_$tool.log"
      done
      # The resident front end, batched device matching and the device prediction check (the System case is the
      # longest and runs its kernels in the cases here too).
      timeout 240 compute-sanitizer --tool memcheck --error-exitcode 9 "$C/lib/ld-linux-x86-64.so.2" --library-path "$LP" \
        "$C/bin/test_gpu_system" --test-case="the resident front end*,match_pairs*,check_prediction*" \
        > "$OUT/sanitizer_memcheck_system.log" 2>&1
      echo "compute-sanitizer memcheck test_gpu_system: exit $?"; grep -h "ERROR SUMMARY" "$OUT/sanitizer_memcheck_system.log" ;;
    profile)
      # The limiting factor of the kernels behind the targets (Speed Of Light, memory workload, occupancy).
      for k in match_pixels edge_linearize track_linearize; do
        ncu --clock-control none --section SpeedOfLight --section MemoryWorkloadAnalysis --section Occupancy \
          --section LaunchStats --section ComputeWorkloadAnalysis --section WarpStateStats \
          -k "regex:$k" -c 1 "$C/lib/ld-linux-x86-64.so.2" --library-path "$LP" "$C/bin/bench_gpu" \
          --benchmark_filter="BM_match_gpu_half/2|BM_backend_linearize_gpu/1|BM_track_gpu/real_time$" \
          --benchmark_min_time=0.01 > "$OUT/ncu_$k.txt" 2>&1
        echo "ncu $k: exit $?"
        grep -E "Throughput|Duration|Achieved Occupancy|Theoretical Occupancy|Registers Per|Stall|Issue Slots Busy|Bottleneck|bound" "$OUT/ncu_$k.txt" | head -24
      done ;;
    timeline)
      # Kernel, copy and API time of a backend optimisation and of tracking (nsys, when the device has it).
      if command -v nsys > /dev/null; then
        nsys profile --force-overwrite true -o "$OUT/timeline" --trace cuda "$C/lib/ld-linux-x86-64.so.2" \
          --library-path "$LP" "$C/bin/bench_gpu" --benchmark_filter='BM_backend_optimize_gpu/1$|BM_track_gpu/real_time$' \
          --benchmark_min_time=0.2 > "$OUT/nsys_run.txt" 2>&1
        echo "nsys: exit $?"
        nsys stats --report cuda_gpu_kern_sum --report cuda_api_sum --report cuda_gpu_mem_time_sum "$OUT/timeline.nsys-rep" \
          > "$OUT/nsys_stats.txt" 2>&1
        head -60 "$OUT/nsys_stats.txt"
      else
        echo "timeline: no nsys on this machine"
      fi ;;
  esac
  tar -czf "$DEST/logs.tgz" -C "$OUT" .
done
