# libFuzzer targets (clang only): cmake -S . -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ -DRAYSLAM_BUILD_FUZZERS=ON
#   build-fuzz/bin/fuzz_g2o fuzz/corpus/g2o -max_total_time=60
# Built with -fsanitize=fuzzer,address,undefined; any crash, sanitizer report or non-rayslam exception fails.
foreach(t fuzz_g2o fuzz_trajectory)
  add_executable(${t} ${t}.cpp)
  target_link_libraries(${t} PRIVATE rayslam::rayslam)
  target_compile_options(${t} PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -g -O1)
  target_link_options(${t} PRIVATE -fsanitize=fuzzer,address,undefined)
  set_target_properties(${t} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
endforeach()
