#!/usr/bin/env bash
# A short device lease's run of the prebuilt carry (scripts/make_device_carry.sh --prebuilt BUILD): the GPU parity
# tests, the benchmark rows behind issue 22's targets, the demo's per-frame time and the limiting kernels' counters,
# each step's output under ${OUT:-gpu-out} as soon as it ends.
#   tar -xzf .device-carry.tgz && OUT=$OUT scripts/gpu_quick.sh
set -u
cd "$(dirname "$0")/.."
C=$PWD/.device-carry
D=${OUT:-$PWD/gpu-out}
mkdir -p "$D"
drv=$(ldconfig -p | awk '/libcuda\.so\.1/ {print $NF; exit}')
LP="$C/lib${drv:+:$(dirname "$drv")}:/usr/local/nvidia/lib64"
L=("$C/lib/ld-linux-x86-64.so.2" --library-path "$LP")
nvidia-smi -L | tee "$D/device.txt"
t() { local name=$1 limit=$2; shift 2; timeout "$limit" "${L[@]}" "$C/bin/$name" "$@" > "$D/$name.log" 2>&1
      echo "$name: exit $?"; grep -h "FAILED\|ERROR\|test cases\|assertions" "$D/$name.log" | head -10; }
t test_gpu_parity 150
t test_gpu_bundle 120
timeout 240 "${L[@]}" "$C/bin/bench_gpu_ba" --benchmark_repetitions=3 --benchmark_report_aggregates_only=true \
  > "$D/bench_gpu_ba.txt" 2>&1
echo "bench_gpu_ba: exit $?"; grep -v "_mean\|_stddev\|_cv" "$D/bench_gpu_ba.txt" | tail -12
timeout 200 "${L[@]}" "$C/bin/bench_gpu" --benchmark_min_time=0.1 --benchmark_repetitions=3 \
  --benchmark_report_aggregates_only=true \
  --benchmark_filter='BM_track_gpu|BM_track_par|BM_backend_optimize_gpu|BM_backend_iteration_gpu/1|BM_backend_linearize_gpu/1|BM_backend_growth|BM_match_gpu_half/2|BM_frontend_frame_gpu/0' \
  > "$D/bench_gpu.txt" 2>&1
echo "bench_gpu: exit $?"; grep -v "_mean\|_stddev\|_cv" "$D/bench_gpu.txt" | tail -30
t test_cuda_host 60
t test_gpu_system 240
mkdir -p "$D/demo_cuda"
timeout 60 "${L[@]}" "$C/bin/rayslam-demo" --trajectory "$C/fr1_xyz_groundtruth.txt" --policy cuda --frames 80 \
  --width 512 --height 384 --out "$D/demo_cuda" > "$D/demo_cuda/stdout.txt" 2>&1
echo "demo cuda: exit $?"; cat "$D/demo_cuda/report.json" 2>/dev/null; echo
for k in edge_linearize match_pixels track_linearize; do
  timeout 60 ncu --clock-control none --section SpeedOfLight --section Occupancy --section LaunchStats \
    --section WarpStateStats -k "regex:$k" -c 1 "${L[@]}" "$C/bin/bench_gpu" \
    --benchmark_filter="BM_match_gpu_half/2|BM_backend_linearize_gpu/1|BM_track_gpu/real_time$" \
    --benchmark_min_time=0.01 > "$D/ncu_$k.txt" 2>&1
  echo "ncu $k: exit $?"
  grep -E "Duration|Throughput|Achieved Occupancy|Theoretical Occupancy|Registers Per|Stall|Block Limit" "$D/ncu_$k.txt" | head -16
done
