# FindCHOLMOD
# -----------
# Finds CHOLMOD (SuiteSparse) where no CMake config is shipped (Debian 12's SuiteSparse 5.12 ships none and no
# pkg-config file either). Defines the imported target SuiteSparse::CHOLMOD — the name SuiteSparse >= 7 and Ceres's
# own find module use, so both coexist — plus CHOLMOD_FOUND, CHOLMOD_VERSION, CHOLMOD_INCLUDE_DIR, CHOLMOD_LIBRARIES.
#
# The target is UNKNOWN (not INTERFACE) so that Ceres's module may re-set IMPORTED_LOCATION on it.
# A SuiteSparse >= 7 config, when present, is used first.

if(TARGET SuiteSparse::CHOLMOD)
  set(CHOLMOD_FOUND TRUE)
  return()
endif()

find_package(CHOLMOD CONFIG QUIET NO_CMAKE_PACKAGE_REGISTRY)
if(CHOLMOD_FOUND AND TARGET SuiteSparse::CHOLMOD)
  return()
endif()

find_path(CHOLMOD_INCLUDE_DIR NAMES cholmod.h PATH_SUFFIXES suitesparse SuiteSparse)
find_library(CHOLMOD_LIBRARY NAMES cholmod)
set(_cholmod_deps suitesparseconfig amd colamd camd ccolamd)
set(_cholmod_dep_libs "")
set(_cholmod_deps_ok TRUE)
foreach(_d IN LISTS _cholmod_deps)
  string(TOUPPER "${_d}" _D)
  find_library(CHOLMOD_${_D}_LIBRARY NAMES ${_d})
  mark_as_advanced(CHOLMOD_${_D}_LIBRARY)
  if(CHOLMOD_${_D}_LIBRARY)
    list(APPEND _cholmod_dep_libs "${CHOLMOD_${_D}_LIBRARY}")
  elseif(NOT _d STREQUAL "camd" AND NOT _d STREQUAL "ccolamd")
    set(_cholmod_deps_ok FALSE)
  endif()
endforeach()

if(CHOLMOD_INCLUDE_DIR)
  foreach(_h cholmod.h cholmod_core.h)
    if(EXISTS "${CHOLMOD_INCLUDE_DIR}/${_h}")
      file(STRINGS "${CHOLMOD_INCLUDE_DIR}/${_h}" _ver REGEX "^#define CHOLMOD_(MAIN|SUB)_VERSION[ \t]+[0-9]+")
      if(_ver)
        string(REGEX REPLACE ".*CHOLMOD_MAIN_VERSION[ \t]+([0-9]+).*" "\\1" _maj "${_ver}")
        string(REGEX REPLACE ".*CHOLMOD_SUB_VERSION[ \t]+([0-9]+).*" "\\1" _min "${_ver}")
        file(STRINGS "${CHOLMOD_INCLUDE_DIR}/${_h}" _sub REGEX "^#define CHOLMOD_SUBSUB_VERSION[ \t]+[0-9]+")
        string(REGEX REPLACE ".*CHOLMOD_SUBSUB_VERSION[ \t]+([0-9]+).*" "\\1" _pat "${_sub}")
        set(CHOLMOD_VERSION "${_maj}.${_min}.${_pat}")
        break()
      endif()
    endif()
  endforeach()
endif()

include(FindPackageHandleStandardArgs)
find_package_handle_standard_args(CHOLMOD
  REQUIRED_VARS CHOLMOD_LIBRARY CHOLMOD_INCLUDE_DIR _cholmod_deps_ok
  VERSION_VAR CHOLMOD_VERSION)

if(CHOLMOD_FOUND)
  set(CHOLMOD_LIBRARIES "${CHOLMOD_LIBRARY};${_cholmod_dep_libs}")
  add_library(SuiteSparse::CHOLMOD UNKNOWN IMPORTED)
  set_target_properties(SuiteSparse::CHOLMOD PROPERTIES
    IMPORTED_LOCATION "${CHOLMOD_LIBRARY}"
    INTERFACE_INCLUDE_DIRECTORIES "${CHOLMOD_INCLUDE_DIR}"
    INTERFACE_LINK_LIBRARIES "${_cholmod_dep_libs}")
endif()
mark_as_advanced(CHOLMOD_INCLUDE_DIR CHOLMOD_LIBRARY)
