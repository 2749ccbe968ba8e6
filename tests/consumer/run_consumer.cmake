# cmake -DMODE=package|subdirectory|fetchcontent -DRAYSLAM_SOURCE_DIR=… -DRAYSLAM_BINARY_DIR=… -DWORK_DIR=… -P
function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "consumer (${MODE}): command failed (${rc}): ${ARGN}\n${out}\n${err}")
  endif()
  message(STATUS "${out}")
endfunction()

file(REMOVE_RECURSE "${WORK_DIR}")
file(MAKE_DIRECTORY "${WORK_DIR}")
set(args -S "${RAYSLAM_SOURCE_DIR}/tests/consumer/project" -B "${WORK_DIR}/build" -G "${GENERATOR}"
         -DCMAKE_CXX_COMPILER=${CXX_COMPILER} -DCMAKE_BUILD_TYPE=Release -DCONSUME=${MODE}
         -DRAYSLAM_SOURCE_DIR=${RAYSLAM_SOURCE_DIR})
if(MODE STREQUAL "package")
  run(${CMAKE_COMMAND} --install "${RAYSLAM_BINARY_DIR}" --prefix "${WORK_DIR}/install")
  list(APPEND args "-DCMAKE_PREFIX_PATH=${WORK_DIR}/install")
endif()
run(${CMAKE_COMMAND} ${args})
run(${CMAKE_COMMAND} --build "${WORK_DIR}/build")
run("${WORK_DIR}/build/consumer")
