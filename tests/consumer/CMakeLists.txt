# Three ways to consume rayslam, each built and run by CTest:
#   package      — find_package(rayslam CONFIG) after `cmake --install`
#   subdirectory — add_subdirectory(<rayslam source>)
#   fetchcontent — FetchContent from a local path
#   nocholmod    — add_subdirectory with CHOLMOD unfindable: configures with the Eigen fallback message
foreach(mode package subdirectory fetchcontent nocholmod)
  add_test(NAME consumer_${mode}
           COMMAND ${CMAKE_COMMAND}
                   -DMODE=${mode}
                   -DRAYSLAM_SOURCE_DIR=${PROJECT_SOURCE_DIR}
                   -DRAYSLAM_BINARY_DIR=${PROJECT_BINARY_DIR}
                   -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/${mode}
                   -DGENERATOR=${CMAKE_GENERATOR}
                   -DCXX_COMPILER=${CMAKE_CXX_COMPILER}
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/run_consumer.cmake)
  set_tests_properties(consumer_${mode} PROPERTIES TIMEOUT 600 LABELS consumer)
endforeach()
# The install step reads the build tree; run it alone.
set_tests_properties(consumer_package PROPERTIES RUN_SERIAL TRUE)
