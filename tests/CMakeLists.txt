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
rayslam_add_test(test_lie_sim3 lie/test_sim3.cpp lie/test_w_coeffs.cpp)
rayslam_add_test(test_lie_api lie/test_api.cpp lie/test_bad_input.cpp)
rayslam_add_test(test_camera camera/test_camera.cpp)
rayslam_add_test(test_distortion camera/test_distortion.cpp)
# Cross-check against OpenCV's projectPoints / fisheye.projectPoints (test-only peer, Python): run with BUILD/venv's
# Python when scripts/test_venv.sh made it, else the system one; skipped (exit 77) where cv2 is absent.
add_executable(project_points camera/project_points.cpp)
target_link_libraries(project_points PRIVATE rayslam::rayslam)
find_package(Python3 COMPONENTS Interpreter QUIET)
if(EXISTS ${CMAKE_BINARY_DIR}/venv/bin/python)
  set(RAYSLAM_TEST_PYTHON ${CMAKE_BINARY_DIR}/venv/bin/python)
elseif(Python3_Interpreter_FOUND)
  set(RAYSLAM_TEST_PYTHON ${Python3_EXECUTABLE})
endif()
if(RAYSLAM_TEST_PYTHON)
  add_test(NAME "camera: radial-tangential and equidistant projections equal OpenCV's to 1e-9 px"
           COMMAND ${RAYSLAM_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/camera/opencv_crosscheck.py
                   $<TARGET_FILE:project_points>)
  set_tests_properties("camera: radial-tangential and equidistant projections equal OpenCV's to 1e-9 px"
                       PROPERTIES SKIP_RETURN_CODE 77)
endif()
rayslam_add_test(test_robust robust/test_robust.cpp)
rayslam_add_test(test_cholesky core/test_cholesky.cpp)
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
if(RAYSLAM_WITH_CUDA AND RAYSLAM_WITH_GPU_TESTS)
  add_subdirectory(gpu)
elseif(RAYSLAM_WITH_CUDA)
  # Without a GPU here the GPU tests are not compiled (≈ 10 CPU-minutes of nvcc) unless -DRAYSLAM_GPU_TESTS=ON asks
  # for them (to carry to a GPU machine: scripts/make_device_carry.sh); CTest reports them as skipped.
  add_test(NAME "gpu: the GPU tests (tests/gpu/) are not built: no GPU on this machine (-DRAYSLAM_GPU_TESTS=ON builds them)"
           COMMAND ${CMAKE_COMMAND} -E false)
  set_tests_properties("gpu: the GPU tests (tests/gpu/) are not built: no GPU on this machine (-DRAYSLAM_GPU_TESTS=ON builds them)"
                       PROPERTIES SKIP_RETURN_CODE 1 LABELS gpu)
endif()
rayslam_add_test(test_match match/test_match.cpp match/test_match_simd.cpp)
rayslam_add_test(test_match_steps match/test_match_steps.cpp)
rayslam_add_test(test_track track/test_track.cpp track/test_track_simd.cpp)
rayslam_add_test(test_fusion track/test_fusion.cpp)
rayslam_add_test(test_synth synth/test_synth.cpp synth/test_synth_random.cpp)
rayslam_add_test(test_landmarks synth/test_landmarks.cpp)
rayslam_add_test(test_trajectory io/test_trajectory.cpp)
rayslam_add_test(test_camera_calibration io/test_camera_calibration.cpp)
rayslam_add_test(test_triangulation geometry/test_triangulation.cpp)
rayslam_add_test(test_ransac geometry/test_ransac.cpp)
rayslam_add_test(test_absolute_pose geometry/test_absolute_pose.cpp)
rayslam_add_test(test_two_view geometry/test_two_view.cpp geometry/test_two_view_models.cpp)
rayslam_add_test(test_align eval/test_align.cpp)
rayslam_add_test(test_pose_graph solve/test_pose_graph.cpp solve/test_pose_graph_start.cpp)
rayslam_add_test(test_dense_backend solve/test_dense_backend.cpp)
rayslam_add_test(test_openmp_serial solve/test_openmp_serial.cpp)
rayslam_add_test(test_schur solve/test_schur.cpp)
rayslam_add_test(test_bundle_problem ba/test_bundle_problem.cpp ba/test_bundle_policy.cpp)
rayslam_add_test(test_bundle_map ba/test_bundle_map.cpp)
rayslam_add_test(test_bal io/test_bal.cpp)
rayslam_add_test(test_bundler io/test_bundler.cpp)
rayslam_add_test(test_bal_bundle ba/test_bal_bundle.cpp)
rayslam_add_test(test_inertial inertial/test_preintegration.cpp inertial/test_imu_factor.cpp inertial/test_synthetic_imu.cpp
               inertial/test_vi_alignment.cpp inertial/test_vi_smoother.cpp)
# Cross-check against GTSAM's preintegration and ImuFactor (test-only peer, Python; skipped without the wheel).
add_executable(imu_preintegrate inertial/imu_preintegrate.cpp)
target_link_libraries(imu_preintegrate PRIVATE rayslam::rayslam)
if(RAYSLAM_TEST_PYTHON)
  set(RAYSLAM_IMU_CROSSCHECK "inertial: preintegration, covariance, bias Jacobians and IMU factor equal GTSAM's to 1e-9")
  add_test(NAME "${RAYSLAM_IMU_CROSSCHECK}"
           COMMAND ${RAYSLAM_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/inertial/gtsam_imu_crosscheck.py
                   $<TARGET_FILE:imu_preintegrate>)
  set_tests_properties("${RAYSLAM_IMU_CROSSCHECK}" PROPERTIES SKIP_RETURN_CODE 77)
endif()
# Bundle adjustment against Ceres (a test-only peer: Ceres is never a dependency of the library).
if(Ceres_FOUND)
  rayslam_add_test(test_ba_ceres ba/test_ba_ceres.cpp)
  target_link_libraries(test_ba_ceres PRIVATE Ceres::ceres)
  set(RAYSLAM_GTSAM_TESTS test_bal test_bundler test_bal_bundle test_ba_ceres)
else()
  message(STATUS "rayslam: Ceres not found, the BA comparison against Ceres is skipped")
  set(RAYSLAM_GTSAM_TESTS test_bal test_bundler test_bal_bundle)
endif()
# The gtsam wheel's real problems (scripts/test_venv.sh installs gtsam in BUILD/venv); without it those cases skip.
if(RAYSLAM_TEST_PYTHON)
  execute_process(COMMAND ${RAYSLAM_TEST_PYTHON} -c "import gtsam, os; print(os.path.join(os.path.dirname(gtsam.__file__), 'Data'))"
                  OUTPUT_VARIABLE RAYSLAM_GTSAM_DATA_DIR OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
endif()
if(RAYSLAM_GTSAM_DATA_DIR AND EXISTS ${RAYSLAM_GTSAM_DATA_DIR})
  message(STATUS "rayslam: gtsam's data for the BA tests: ${RAYSLAM_GTSAM_DATA_DIR}")
  foreach(t ${RAYSLAM_GTSAM_TESTS})
    target_compile_definitions(${t} PRIVATE RAYSLAM_GTSAM_DATA_DIR="${RAYSLAM_GTSAM_DATA_DIR}")
  endforeach()
else()
  message(STATUS "rayslam: no gtsam wheel in the test venv: the tests on gtsam's BA data skip")
endif()
# Property-based solver tests (rapidcheck: random problems, shrinking to a minimal failing case).
find_package(rapidcheck QUIET)
if(rapidcheck_FOUND)
  rayslam_add_test(test_pose_graph_properties solve/test_pose_graph_properties.cpp)
  target_link_libraries(test_pose_graph_properties PRIVATE rapidcheck)
  rayslam_add_test(test_dense_backend_properties solve/test_dense_backend_properties.cpp)
  target_link_libraries(test_dense_backend_properties PRIVATE rapidcheck)
else()
  message(STATUS "rayslam: rapidcheck not found (librapidcheck-dev), the property-based solver tests are skipped")
endif()
rayslam_add_test(test_system slam/test_system.cpp)
rayslam_add_test(test_system_parts slam/test_system_parts.cpp)
rayslam_add_test(test_relocalization slam/test_relocalization.cpp)
rayslam_add_test(test_system_inertial slam/test_system_inertial.cpp)
rayslam_add_test(test_trajectory_error eval/test_trajectory_error.cpp)
rayslam_add_test(test_trajectory_order io/test_trajectory_order.cpp)
rayslam_add_test(test_retrieval retrieval/test_retrieval.cpp)
rayslam_add_test(test_ply_svg io/test_ply_svg.cpp)
if(TARGET rayslam-demo AND TARGET rayslam-ate AND TARGET rayslam-pgo)
  add_subdirectory(programs)
endif()
rayslam_add_test(test_bad_input_matrix hardening/test_bad_input_matrix.cpp)
rayslam_add_test(test_outcomes hardening/test_outcomes.cpp)

# Every test case name must survive CTest's list splitting.
add_test(NAME "test names: no semicolon in a test case name"
         COMMAND ${CMAKE_COMMAND} -DROOT=${CMAKE_CURRENT_SOURCE_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/support/check_test_names.cmake)

# The Python package (python/): pytest over ${CMAKE_BINARY_DIR}/python, one CTest test per file, after the C++
# engine wrote the MASt3R case the drop-in kernels are compared with (make_mast3r_case). Without pytest in the
# package's Python they are not registered (scripts/test_venv.sh installs it).
if(RAYSLAM_WITH_PYTHON)
  execute_process(COMMAND ${RAYSLAM_PYTHON_EXECUTABLE} -c "import pytest, numpy" RESULT_VARIABLE _rayslam_pytest_rc
                  OUTPUT_QUIET ERROR_QUIET)
  if(_rayslam_pytest_rc EQUAL 0)
    add_executable(make_mast3r_case python/make_mast3r_case.cpp)
    target_link_libraries(make_mast3r_case PRIVATE rayslam::rayslam)
    target_include_directories(make_mast3r_case PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
    set(_case ${CMAKE_BINARY_DIR}/mast3r_case)
    add_test(NAME "python: the C++ engine writes the MASt3R case"
             COMMAND make_mast3r_case ${_case})
    set_tests_properties("python: the C++ engine writes the MASt3R case" PROPERTIES FIXTURES_SETUP mast3r_case)
    file(GLOB _rayslam_pytests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/python/test_*.py)
    foreach(f ${_rayslam_pytests})
      get_filename_component(n ${f} NAME)
      add_test(NAME "python: ${n}" COMMAND ${RAYSLAM_PYTHON_EXECUTABLE} -m pytest -q -p no:cacheprovider ${f})
      # pytest's 5 (nothing collected): a file whose every test skips at import (no torch, no GPU) reports as skipped
      set_tests_properties("python: ${n}" PROPERTIES FIXTURES_REQUIRED mast3r_case SKIP_RETURN_CODE 5
                           ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;RAYSLAM_MAST3R_CASE=${_case};RAYSLAM_SOURCE_DIR=${PROJECT_SOURCE_DIR};RAYSLAM_BIN_DIR=${CMAKE_BINARY_DIR}/bin")
    endforeach()
  else()
    message(STATUS "rayslam: no pytest/numpy in ${RAYSLAM_PYTHON_EXECUTABLE}: the Python tests are not registered")
  endif()
endif()
