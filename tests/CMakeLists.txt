find_package(doctest REQUIRED)
include(doctest)

add_library(rayslam_test_main OBJECT main.cpp)
target_link_libraries(rayslam_test_main PUBLIC doctest::doctest)

# One executable per area; the doctest main is compiled once. Each test case becomes one CTest test.
function(rayslam_add_test name)
  add_executable(${name} ${ARGN} $<TARGET_OBJECTS:rayslam_test_main>)
  target_link_libraries(${name} PRIVATE rayslam::rayslam doctest::doctest)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE RAYSLAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(${name} PRIVATE -Wall -Wextra -Wpedantic)
  endif()
  doctest_discover_tests(${name} TEST_PREFIX "${name}: ")
endfunction()

rayslam_add_test(test_lie_so3 lie/test_so3.cpp)
rayslam_add_test(test_lie_se3 lie/test_se3.cpp)
rayslam_add_test(test_lie_sim3 lie/test_sim3.cpp)
rayslam_add_test(test_lie_api lie/test_api.cpp lie/test_bad_input.cpp)
rayslam_add_test(test_camera camera/test_camera.cpp)
rayslam_add_test(test_robust robust/test_robust.cpp)
rayslam_add_test(test_readme_example test_readme_example.cpp)

# ceres::Jet through the groups (header-only use of Ceres; Ceres is never a dependency of the library).
find_path(RAYSLAM_CERES_JET_INCLUDE ceres/jet.h)
if(RAYSLAM_CERES_JET_INCLUDE)
  rayslam_add_test(test_lie_jet lie/test_jet.cpp)
  target_include_directories(test_lie_jet PRIVATE ${RAYSLAM_CERES_JET_INCLUDE})
else()
  message(STATUS "rayslam: ceres/jet.h not found, the ceres::Jet compile test is skipped")
endif()

add_subdirectory(consumer)
if(RAYSLAM_WITH_CUDA)
  add_subdirectory(gpu)
endif()
