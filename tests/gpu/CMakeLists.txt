# GPU tests: compiled whenever nvcc is found (also on CI machines without a GPU); they exit 77 without a device and
# CTest reports them as skipped.
add_executable(test_gpu_foundation_smoke test_gpu_foundation_smoke.cu)
target_link_libraries(test_gpu_foundation_smoke PRIVATE rayslam::rayslam rayslam_cuda_flags)
target_include_directories(test_gpu_foundation_smoke PRIVATE ${PROJECT_SOURCE_DIR}/cuda)
set_target_properties(test_gpu_foundation_smoke PROPERTIES CUDA_STANDARD 17 CUDA_STANDARD_REQUIRED ON)
add_test(NAME gpu_foundation_smoke COMMAND test_gpu_foundation_smoke)
set_tests_properties(gpu_foundation_smoke PROPERTIES SKIP_RETURN_CODE 77 LABELS gpu)
