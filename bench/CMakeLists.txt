find_package(benchmark REQUIRED)
add_executable(bench_frontend bench_frontend.cpp)
target_link_libraries(bench_frontend PRIVATE rayslam::rayslam benchmark::benchmark)
target_include_directories(bench_frontend PRIVATE ${PROJECT_SOURCE_DIR}/tests)
set_target_properties(bench_frontend PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)

if(Ceres_FOUND)  # found by the top-level CMakeLists, before CHOLMOD
  add_executable(bench_pose_graph bench_pose_graph.cpp)
  # Ceres links ATLAS's libf77blas explicitly, which would then serve CHOLMOD's BLAS calls for both libraries; link
  # OpenBLAS first when it is there so that both run on the faster BLAS (the binary prints which one it uses).
  find_library(RAYSLAM_OPENBLAS openblas)
  if(RAYSLAM_OPENBLAS)
    target_link_libraries(bench_pose_graph PRIVATE ${RAYSLAM_OPENBLAS})
  endif()
  target_link_libraries(bench_pose_graph PRIVATE rayslam::rayslam benchmark::benchmark Ceres::ceres)
  target_compile_definitions(bench_pose_graph PRIVATE RAYSLAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  set_target_properties(bench_pose_graph PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
else()
  message(STATUS "rayslam: Ceres not found, bench_pose_graph (the side-by-side pose-graph benchmark) is skipped")
endif()

if(RAYSLAM_WITH_CUDA)
  add_executable(bench_gpu bench_gpu.cu)
  target_link_libraries(bench_gpu PRIVATE rayslam::rayslam rayslam_cuda_flags benchmark::benchmark)
  target_include_directories(bench_gpu PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  set_target_properties(bench_gpu PROPERTIES CUDA_STANDARD 17 CUDA_STANDARD_REQUIRED ON
                                             RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
endif()
