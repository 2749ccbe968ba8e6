# GPU tests: compiled when nvcc is found and the machine has a GPU, or with -DRAYSLAM_GPU_TESTS=ON (to carry the
# binaries to a GPU machine); they exit 77 without a device and CTest reports them as skipped.
function(rayslam_add_gpu_test name source)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE rayslam::rayslam rayslam_cuda_flags ${ARGN})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/support ${PROJECT_SOURCE_DIR}/tests)
  set_target_properties(${name} PROPERTIES CUDA_STANDARD 17 CUDA_STANDARD_REQUIRED ON)
  string(REGEX REPLACE "^test_" "" short ${name})
  add_test(NAME ${short} COMMAND ${name})
  set_tests_properties(${short} PROPERTIES SKIP_RETURN_CODE 77 LABELS gpu)
endfunction()

# The foundation (groups, cameras, losses) per element, GPU against CPU.
rayslam_add_gpu_test(test_gpu_foundation_smoke test_gpu_foundation_smoke.cu)
# exec::Cuda against exec::seq: matching, tracking, fusion, backend blocks; runtime errors.
rayslam_add_gpu_test(test_gpu_parity test_gpu_parity.cu doctest::doctest)
# Bundle adjustment on exec::Cuda against exec::seq.
rayslam_add_gpu_test(test_gpu_bundle test_gpu_bundle.cu doctest::doctest)
target_sources(test_gpu_bundle PRIVATE support/dense_reference.cpp)  # Eigen's dense solvers, host-compiled
# slam::System on exec::Cuda against exec::seq.
rayslam_add_gpu_test(test_gpu_system test_gpu_system.cu doctest::doctest)
# The compiled policy (rayslam::cuda_host) from a translation unit the host compiler builds.
add_executable(test_cuda_host test_cuda_host.cpp)
target_link_libraries(test_cuda_host PRIVATE rayslam::cuda_host doctest::doctest)
target_include_directories(test_cuda_host PRIVATE ${PROJECT_SOURCE_DIR}/tests)
add_test(NAME cuda_host COMMAND test_cuda_host)
set_tests_properties(cuda_host PROPERTIES SKIP_RETURN_CODE 77 LABELS gpu)
