add_executable(rayslam-demo demo.cpp)
target_link_libraries(rayslam-demo PRIVATE rayslam::rayslam)
target_compile_definitions(rayslam-demo PRIVATE RAYSLAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
set_target_properties(rayslam-demo PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
