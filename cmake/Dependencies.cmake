# Finds every dependency. Each has a CMake package on Debian 12; on machines
# with no package manager (the GPU machine) the header-only ones are found in
# DDPG_DEPS_DIR instead (scripts/stage_deps.sh fills it from Debian's headers).

find_package(Torch REQUIRED)
# Torch's own flags carry the C++ ABI setting we must match.
add_compile_options(${TORCH_CXX_FLAGS})
set(DDPG_TORCH_CUDA OFF)
if(TORCH_CUDA_LIBRARIES OR CAFFE2_USE_CUDA)
  set(DDPG_TORCH_CUDA ON)
endif()
message(STATUS "ddpg: LibTorch ${Torch_VERSION} (CUDA: ${DDPG_TORCH_CUDA}) from ${Torch_DIR}")

# Which BLAS LibTorch's CPU library will load. Debian's libtorch links
# libblas.so.3, which the alternatives system points at OpenBLAS or at the
# reference BLAS (5-10x slower); wheels link their own (MKL) statically.
set(DDPG_BLAS_DESCRIPTION "unknown")
find_library(DDPG_TORCH_CPU_LIB NAMES torch_cpu HINTS ${TORCH_INSTALL_PREFIX}/lib)
if(DDPG_TORCH_CPU_LIB)
  execute_process(COMMAND ldd ${DDPG_TORCH_CPU_LIB} OUTPUT_VARIABLE _ldd ERROR_QUIET)
  string(REGEX MATCH "libblas\\.so[^ ]* => ([^ ]+)" _blas_line "${_ldd}")
  if(CMAKE_MATCH_1)
    get_filename_component(_blas_real "${CMAKE_MATCH_1}" REALPATH)
    if(_blas_real MATCHES "openblas")
      set(DDPG_BLAS_DESCRIPTION "OpenBLAS (${_blas_real})")
    else()
      set(DDPG_BLAS_DESCRIPTION "reference BLAS (${_blas_real})")
      message(WARNING "ddpg: LibTorch will use the reference BLAS, 5-10x slower. "
                      "Install libopenblas0-pthread.")
    endif()
  elseif(_ldd MATCHES "libmkl")
    set(DDPG_BLAS_DESCRIPTION "MKL (shared)")
  else()
    set(DDPG_BLAS_DESCRIPTION "linked into LibTorch (no libblas.so dependency)")
  endif()
endif()
message(STATUS "ddpg: BLAS: ${DDPG_BLAS_DESCRIPTION}")

# A header-only dependency: its CMake package when there is one, else a plain
# include directory (DDPG_DEPS_DIR, then the system include path).
function(ddpg_header_dep name package target header)
  add_library(${name} INTERFACE)
  find_package(${package} CONFIG QUIET)
  if(TARGET ${target})
    target_link_libraries(${name} INTERFACE ${target})
    message(STATUS "ddpg: ${package}: CMake package ${${package}_VERSION}")
    return()
  endif()
  find_path(${name}_INCLUDE ${header} HINTS ${DDPG_DEPS_DIR} ${DDPG_DEPS_DIR}/include)
  if(NOT ${name}_INCLUDE)
    message(FATAL_ERROR "ddpg: ${package} not found (no CMake package, no ${header}); "
                        "install its Debian package or run scripts/stage_deps.sh")
  endif()
  target_include_directories(${name} SYSTEM INTERFACE ${${name}_INCLUDE})
  message(STATUS "ddpg: ${package}: headers in ${${name}_INCLUDE}")
endfunction()

# fmt. PyTorch 2.x wheels ship their own fmt headers in LibTorch's include
# directory, which then shadow any other fmt: use exactly those, header-only.
# Otherwise the packaged library, else header-only from DDPG_DEPS_DIR.
add_library(ddpg_dep_fmt INTERFACE)
if(NOT TORCH_INSTALL_PREFIX STREQUAL "/usr" AND EXISTS "${TORCH_INSTALL_PREFIX}/include/fmt/format.h")
  target_include_directories(ddpg_dep_fmt SYSTEM INTERFACE "${TORCH_INSTALL_PREFIX}/include")
  target_compile_definitions(ddpg_dep_fmt INTERFACE FMT_HEADER_ONLY=1)
  message(STATUS "ddpg: fmt: header-only, LibTorch's own copy in ${TORCH_INSTALL_PREFIX}/include")
else()
  find_package(fmt CONFIG QUIET)
  if(TARGET fmt::fmt)
    target_link_libraries(ddpg_dep_fmt INTERFACE fmt::fmt)
    message(STATUS "ddpg: fmt ${fmt_VERSION}")
  else()
    find_path(DDPG_FMT_INCLUDE fmt/format.h HINTS ${DDPG_DEPS_DIR} ${DDPG_DEPS_DIR}/include)
    if(NOT DDPG_FMT_INCLUDE)
      message(FATAL_ERROR "ddpg: fmt not found; install libfmt-dev or run scripts/stage_deps.sh")
    endif()
    target_include_directories(ddpg_dep_fmt SYSTEM INTERFACE ${DDPG_FMT_INCLUDE})
    target_compile_definitions(ddpg_dep_fmt INTERFACE FMT_HEADER_ONLY=1)
    message(STATUS "ddpg: fmt: header-only from ${DDPG_FMT_INCLUDE}")
  endif()
endif()

# toml++ header-only everywhere (Debian also ships it as a shared library, built
# with its own settings), so that one setting holds on every machine: shortest
# round-trip float text (std::to_chars) in the TOML we write, 0.95 and not
# 0.94999999999999996.
add_library(ddpg_dep_toml INTERFACE)
find_path(DDPG_TOML_INCLUDE toml++/toml.h HINTS ${DDPG_DEPS_DIR} ${DDPG_DEPS_DIR}/include)
if(NOT DDPG_TOML_INCLUDE)
  message(FATAL_ERROR "ddpg: toml++ not found; install libtomlplusplus-dev or run scripts/stage_deps.sh")
endif()
target_include_directories(ddpg_dep_toml SYSTEM INTERFACE ${DDPG_TOML_INCLUDE})
target_compile_definitions(ddpg_dep_toml INTERFACE TOML_HEADER_ONLY=1 TOML_FLOAT_CHARCONV=1)
message(STATUS "ddpg: toml++: header-only from ${DDPG_TOML_INCLUDE}")
ddpg_header_dep(ddpg_dep_cli11 CLI11 CLI11::CLI11 CLI/CLI.hpp)
ddpg_header_dep(ddpg_dep_json nlohmann_json nlohmann_json::nlohmann_json nlohmann/json.hpp)

# The BLAS the CPU engine calls (cpu_engine.cpp: cblas_sgemm): OpenBLAS through
# its own CMake package (Debian's libopenblas-dev ships one), or a copy staged in
# DDPG_DEPS_DIR/openblas by scripts/stage_deps.sh (the GPU machine). Debian's
# LibTorch loads the same libopenblas.so.0, so one OpenBLAS serves both. Without
# one the build has no engine and every update takes the reference path.
add_library(ddpg_dep_blas INTERFACE)
set(DDPG_HAVE_BLAS OFF)
if(EXISTS "${DDPG_DEPS_DIR}/openblas/lib/libopenblas.so.0")  # staged and unpacked
  find_package(OpenBLAS CONFIG QUIET PATHS ${DDPG_DEPS_DIR}/openblas NO_DEFAULT_PATH)
else()
  find_package(OpenBLAS CONFIG QUIET)
endif()
list(GET OpenBLAS_LIBRARIES 0 _openblas_lib)
if(OpenBLAS_FOUND AND EXISTS "${_openblas_lib}" AND EXISTS "${OpenBLAS_INCLUDE_DIRS}/cblas.h")
  set(DDPG_HAVE_BLAS ON)
  target_include_directories(ddpg_dep_blas SYSTEM INTERFACE ${OpenBLAS_INCLUDE_DIRS})
  target_link_libraries(ddpg_dep_blas INTERFACE ${OpenBLAS_LIBRARIES})
  target_compile_definitions(ddpg_dep_blas INTERFACE DDPG_HAVE_BLAS=1 DDPG_HAVE_OPENBLAS=1
                             DDPG_BLAS_NAME="OpenBLAS ${OpenBLAS_VERSION}")
  message(STATUS "ddpg: CPU engine BLAS: OpenBLAS ${OpenBLAS_VERSION} (${OpenBLAS_LIBRARIES})")
else()
  message(WARNING "ddpg: no OpenBLAS found (libopenblas-dev): the CPU engine is left out, updates take the "
                  "slower reference path")
endif()
