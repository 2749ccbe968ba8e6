# Fails when a doctest TEST_CASE name holds a semicolon: CTest splits such a name into two tests that then match
# nothing (both report "Failed" in 0.00 s). Run as: cmake -DROOT=<tests dir> -P check_test_names.cmake
file(GLOB_RECURSE sources "${ROOT}/*.cpp")
set(bad "")
foreach(f ${sources})
  file(STRINGS "${f}" lines REGEX "TEST_CASE\\(\"[^\"]*\;")
  foreach(l ${lines})
    string(APPEND bad "\n  ${f}: ${l}")
  endforeach()
endforeach()
if(bad)
  message(FATAL_ERROR "test case names with a semicolon (CTest splits them):${bad}")
endif()
