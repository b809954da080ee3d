cmake_minimum_required(VERSION 3.18)
project(ddpg VERSION 0.1.0 LANGUAGES CXX)

# C++17, one namespace `ddpg`. Works against Debian's libtorch-dev 1.13 and the
# LibTorch inside a PyTorch 2.x wheel (CUDA builds on the GPU machine).
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
# Position-independent code everywhere (shared libraries, PIE programs).
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(DDPG_BUILD_TESTS "Build the googletest suite" ON)
option(DDPG_USE_PCH "Precompile the LibTorch headers (much faster rebuilds)" ON)
option(DDPG_WITH_RENDER "Build `ddpg render` when Cairo and giflib are found" ON)
set(DDPG_SANITIZE "" CACHE STRING "Sanitizers to build with, e.g. address,undefined")
set(DDPG_DEPS_DIR "${PROJECT_SOURCE_DIR}/.deps" CACHE PATH
    "Plain include directory searched for header-only dependencies (machines without packages)")

list(APPEND CMAKE_MODULE_PATH "${PROJECT_SOURCE_DIR}/cmake")
include(Dependencies)
include(GNUInstallDirs)
# Installed programs find the installed libraries next door, and the libraries they link from outside the
# system's directories where they were linked: a PyTorch wheel's LibTorch (the GPU machine's) is in its
# site-packages, and without this the installed libddpg did not find libc10_cuda.so there (2026-12-25).
set(CMAKE_INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR}")
set(CMAKE_INSTALL_RPATH_USE_LINK_PATH ON)

if(DDPG_SANITIZE)
  add_compile_options(-fsanitize=${DDPG_SANITIZE} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${DDPG_SANITIZE})
endif()

# ---- the environment library: Gymnasium-exact ports, no LibTorch -------------
add_library(ddpg_envs SHARED
  envs/src/env.cpp
  envs/src/pendulum.cpp
  envs/src/mountain_car_continuous.cpp
  envs/src/registry.cpp)
add_library(ddpg::envs ALIAS ddpg_envs)
target_include_directories(ddpg_envs PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/envs/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(ddpg_envs PUBLIC cxx_std_17)
# No -ffast-math: the ports must match numpy bit for bit.
target_compile_options(ddpg_envs PRIVATE -Wall -Wextra)
set_target_properties(ddpg_envs PROPERTIES EXPORT_NAME envs POSITION_INDEPENDENT_CODE ON)
target_sources(ddpg_envs PRIVATE envs/src/numpy_random.cpp)
# Gymnasium's MuJoCo v4 tasks, where MuJoCo's C API is found (Debian: libmujoco-dev, 2.2.2).
option(DDPG_WITH_MUJOCO "Build the MuJoCo tasks when MuJoCo is found" ON)
set(DDPG_HAVE_MUJOCO OFF)
if(DDPG_WITH_MUJOCO)
  find_package(mujoco QUIET)
  if(TARGET mujoco::mujoco)
    # Debian's package names /usr/include/libqhull_r, which comes with libqhull-dev.
    get_target_property(_mujoco_includes mujoco::mujoco INTERFACE_INCLUDE_DIRECTORIES)
    foreach(dir ${_mujoco_includes})
      if(NOT EXISTS "${dir}")
        set(_mujoco_missing "${dir}")
      endif()
    endforeach()
  endif()
  if(TARGET mujoco::mujoco AND _mujoco_missing)
    set(_mujoco_why "MuJoCo's CMake package names ${_mujoco_missing}, which is missing (install libqhull-dev): the MuJoCo tasks are left out")
  elseif(TARGET mujoco::mujoco)
    set(DDPG_HAVE_MUJOCO ON)
    target_sources(ddpg_envs PRIVATE envs/src/mujoco/mujoco_env.cpp envs/src/mujoco/half_cheetah.cpp
                   envs/src/mujoco/hopper.cpp envs/src/mujoco/walker2d.cpp envs/src/mujoco/inverted_pendulum.cpp
                   envs/src/mujoco/reacher.cpp envs/src/mujoco/humanoid.cpp envs/src/mujoco/pusher.cpp)
    target_link_libraries(ddpg_envs PRIVATE mujoco::mujoco)
    target_compile_definitions(ddpg_envs PUBLIC DDPG_HAVE_MUJOCO=1)
    target_compile_definitions(ddpg_envs PRIVATE
      DDPG_MUJOCO_ASSETS_SOURCE="${PROJECT_SOURCE_DIR}/envs/mujoco/assets"
      DDPG_MUJOCO_ASSETS_INSTALLED="${CMAKE_INSTALL_FULL_DATADIR}/ddpg/mujoco")
    set(_mujoco_why "MuJoCo ${mujoco_VERSION} from ${mujoco_DIR}")
  else()
    set(_mujoco_why "MuJoCo not found (install libmujoco-dev): the MuJoCo tasks are left out of ddpg env list")
  endif()
else()
  set(_mujoco_why "off (-DDDPG_WITH_MUJOCO=OFF)")
endif()
message(STATUS "ddpg: MuJoCo tasks: ${DDPG_HAVE_MUJOCO}: ${_mujoco_why}")

# ---- the libraries, one per layer --------------------------------------------
# ddpg_base: what every layer shares (config, files, statistics); no LibTorch.
add_library(ddpg_base SHARED
  src/base/config.cpp
  src/base/checkpoint_files.cpp
  src/base/group_file.cpp
  src/base/process.cpp
  src/base/run_files.cpp
  src/base/tensorboard.cpp
  src/base/run_summary.cpp
  src/base/statistics.cpp)
add_library(ddpg::base ALIAS ddpg_base)
target_include_directories(ddpg_base PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(ddpg_base PUBLIC ddpg_envs PRIVATE ddpg_dep_fmt ddpg_dep_toml ddpg_dep_json)
target_compile_options(ddpg_base PRIVATE -Wall -Wextra)
set_target_properties(ddpg_base PROPERTIES EXPORT_NAME base POSITION_INDEPENDENT_CODE ON)

# ddpg_study: `ddpg study`'s files, plans, launchers and reports; no LibTorch (what it needs of the
# training layer, the CLI hands it: StudyOptions).
add_library(ddpg_study SHARED
  src/study/study.cpp
  src/study/study_plan.cpp
  src/study/study_runner.cpp
  src/study/study_slurm.cpp
  src/study/study_report.cpp
  src/study/study_render.cpp)
add_library(ddpg::study ALIAS ddpg_study)
target_link_libraries(ddpg_study PUBLIC ddpg_base PRIVATE ddpg_dep_fmt ddpg_dep_toml ddpg_dep_json)
target_compile_options(ddpg_study PRIVATE -Wall -Wextra)
set_target_properties(ddpg_study PROPERTIES EXPORT_NAME study POSITION_INDEPENDENT_CODE ON)

# ddpg_core: the agent (networks, state, updates), training, policies: LibTorch.
add_library(ddpg_core SHARED
  src/agent/networks.cpp
  src/agent/agent_state.cpp
  src/agent/adam_interop.cpp
  src/agent/update.cpp
  src/agent/reference_update.cpp
  src/agent/cpu_engine.cpp
  src/agent/batched_ddpg.cpp
  src/agent/cuda_graph.cpp
  src/train/build_info.cpp
  src/train/replay_buffer.cpp
  src/train/exploration.cpp
  src/policy/action_map.cpp
  src/train/agents.cpp
  src/train/worker_pool.cpp
  src/train/background_jobs.cpp
  src/train/batched_tests.cpp
  src/train/files_writer.cpp
  src/train/replay_checkpoint.cpp
  src/train/run.cpp
  src/train/run_checkpoint.cpp
  src/train/trainer.cpp
  src/train/group.cpp
  src/train/train_messages.cpp
  src/train/run_directory.cpp
  src/train/bench.cpp
  src/train/checkpoint.cpp
  src/train/probe.cpp
  src/policy/rollout.cpp
  src/policy/policy.cpp)
add_library(ddpg::ddpg ALIAS ddpg_core)
target_include_directories(ddpg_core PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(ddpg_core
  PUBLIC ddpg_base ${TORCH_LIBRARIES}
  PRIVATE ddpg_dep_fmt ddpg_dep_toml ddpg_dep_json ddpg_dep_blas)
target_compile_options(ddpg_core PRIVATE $<$<COMPILE_LANGUAGE:CXX>:-Wall -Wextra>)
target_compile_definitions(ddpg_core PRIVATE
  DDPG_VERSION="${PROJECT_VERSION}"
  DDPG_BLAS_AT_CONFIGURE="${DDPG_BLAS_DESCRIPTION}")
set_target_properties(ddpg_core PROPERTIES OUTPUT_NAME ddpg EXPORT_NAME ddpg
  POSITION_INDEPENDENT_CODE ON)
if(DDPG_USE_PCH)
  target_precompile_headers(ddpg_core PRIVATE <torch/torch.h>)
endif()
if(DDPG_TORCH_CUDA)
  target_compile_definitions(ddpg_core PRIVATE DDPG_HAVE_CUDA=1)  # CUDA graphs (cuda_graph.cpp)
  # build_info.cpp asks the CUDA runtime for free device memory (cudaMemGetInfo).
  find_package(CUDAToolkit QUIET)
  if(TARGET CUDA::cudart)
    target_link_libraries(ddpg_core PRIVATE CUDA::cudart)
  endif()
  # The fused optimizer kernels (src/agent/cuda_kernels.cu), where a CUDA compiler is found; without
  # one the batched update takes its ATen form (fused_optimizer has no effect).
  include(CheckLanguage)
  check_language(CUDA)
  if(CMAKE_CUDA_COMPILER)
    if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES)
      set(CMAKE_CUDA_ARCHITECTURES native)  # the GPU of the machine that builds (LibTorch's package may have set it)
    endif()
    set(CMAKE_CUDA_STANDARD 17)
    enable_language(CUDA)
    target_sources(ddpg_core PRIVATE src/agent/cuda_kernels.cu)
    set_target_properties(ddpg_core PROPERTIES CUDA_ARCHITECTURES "${CMAKE_CUDA_ARCHITECTURES}")
    set_source_files_properties(src/agent/cuda_kernels.cu PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
    target_compile_definitions(ddpg_core PRIVATE DDPG_HAVE_CUDA_KERNELS=1)
    if(CMAKE_CUDA_ARCHITECTURES)
      set(_cuda_kernels "fused optimizer kernels for ${CMAKE_CUDA_ARCHITECTURES}")
    else()  # LibTorch's CMake package sets it OFF and names the architectures in its -gencode flags
      set(_cuda_kernels "fused optimizer kernels for LibTorch's architectures (TORCH_CUDA_ARCH_LIST)")
    endif()
  else()
    set(_cuda_kernels "no CUDA compiler: the batched update's ATen form only")
  endif()
  message(STATUS "ddpg: CUDA kernels: ${_cuda_kernels}")
endif()
# The engine's loops: `#pragma omp simd` reductions, and no errno so that
# sqrt vectorizes; its own flags cannot share the precompiled header.
set_source_files_properties(src/agent/cpu_engine.cpp PROPERTIES
  COMPILE_OPTIONS "-fopenmp-simd;-fno-math-errno"
  SKIP_PRECOMPILE_HEADERS ON)

# ---- the one command-line program --------------------------------------------
add_executable(ddpg_cli
  src/cli/main.cpp
  src/cli/env_commands.cpp
  src/cli/train_commands.cpp
  src/cli/policy_commands.cpp
  src/cli/render_command.cpp
  src/cli/study_commands.cpp
  src/cli/study_task.cpp)
target_link_libraries(ddpg_cli PRIVATE ddpg_core ddpg_study ddpg_dep_fmt ddpg_dep_cli11 ddpg_dep_toml ddpg_dep_json)
# `ddpg study` draws its figures with matplotlib: Debian's /usr/bin/python3 has it
# (the first python3 on PATH may not); DDPG_PYTHON overrides at run time.
find_program(DDPG_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT DDPG_PYTHON)
  find_program(DDPG_PYTHON NAMES python3)
endif()
target_compile_definitions(ddpg_cli PRIVATE DDPG_SCRIPTS_DIR="${PROJECT_SOURCE_DIR}/scripts"
  DDPG_DEFAULT_PYTHON="$<IF:$<BOOL:${DDPG_PYTHON}>,${DDPG_PYTHON},python3>")
target_compile_options(ddpg_cli PRIVATE -Wall -Wextra)
set_target_properties(ddpg_cli PROPERTIES OUTPUT_NAME ddpg)
if(DDPG_USE_PCH)
  # Its own: a library PCH (-fPIC) cannot serve an executable (-fPIE).
  target_precompile_headers(ddpg_cli PRIVATE <torch/torch.h>)
endif()

# REPRODUCTION.md's optimal-control line: dynamic programming on Pendulum-v1 (bench/pendulum_optimum.cpp).
add_executable(pendulum_optimum bench/pendulum_optimum.cpp)
target_link_libraries(pendulum_optimum PRIVATE ddpg_envs)
target_compile_options(pendulum_optimum PRIVATE -Wall -Wextra)
find_package(Threads REQUIRED)
target_link_libraries(pendulum_optimum PRIVATE Threads::Threads)

# ---- optional rendering (Cairo draws, giflib encodes) ---------------------------
set(DDPG_HAVE_RENDER OFF)
if(DDPG_WITH_RENDER)
  find_package(PkgConfig QUIET)
  if(PkgConfig_FOUND)
    pkg_check_modules(DDPG_CAIRO QUIET IMPORTED_TARGET cairo)
  endif()
  find_package(GIF QUIET)
  if(DDPG_CAIRO_FOUND AND GIF_FOUND)
    set(DDPG_HAVE_RENDER ON)
    target_sources(ddpg_core PRIVATE src/policy/render.cpp)
    target_link_libraries(ddpg_core PRIVATE PkgConfig::DDPG_CAIRO GIF::GIF)
    target_compile_definitions(ddpg_core PUBLIC DDPG_HAVE_RENDER=1)
  endif()
endif()
message(STATUS "ddpg: rendering (ddpg render): ${DDPG_HAVE_RENDER}")
# The MuJoCo tasks drawn by MuJoCo's renderer on Mesa's off-screen software OpenGL (libosmesa6-dev).
set(DDPG_HAVE_MUJOCO_RENDER OFF)
if(DDPG_HAVE_RENDER AND DDPG_HAVE_MUJOCO)
  find_path(DDPG_OSMESA_INCLUDE GL/osmesa.h)
  find_library(DDPG_OSMESA_LIBRARY OSMesa)
  if(DDPG_OSMESA_INCLUDE AND DDPG_OSMESA_LIBRARY)
    set(DDPG_HAVE_MUJOCO_RENDER ON)
    target_sources(ddpg_core PRIVATE src/policy/mujoco_render.cpp)
    target_include_directories(ddpg_core PRIVATE ${DDPG_OSMESA_INCLUDE})
    target_link_libraries(ddpg_core PRIVATE mujoco::mujoco ${DDPG_OSMESA_LIBRARY})
    target_compile_definitions(ddpg_core PRIVATE DDPG_HAVE_MUJOCO_RENDER=1)
  endif()
endif()
message(STATUS "ddpg: drawing the MuJoCo tasks (MuJoCo's renderer on OSMesa): ${DDPG_HAVE_MUJOCO_RENDER}")

# ---- install + package config: find_package(ddpg) then ddpg::ddpg ------------
install(TARGETS ddpg_envs ddpg_base ddpg_study ddpg_core EXPORT ddpgTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS ddpg_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/ddpg envs/include/ddpg DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY configs studies DESTINATION ${CMAKE_INSTALL_DATADIR}/ddpg)
install(DIRECTORY envs/mujoco/assets/ DESTINATION ${CMAKE_INSTALL_DATADIR}/ddpg/mujoco)
install(FILES scripts/study_figures.py DESTINATION ${CMAKE_INSTALL_DATADIR}/ddpg)
install(EXPORT ddpgTargets NAMESPACE ddpg:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/ddpg)
include(CMakePackageConfigHelpers)
configure_package_config_file(cmake/ddpgConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/ddpgConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/ddpg)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/ddpgConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/ddpgConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/ddpgConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/ddpg)

if(DDPG_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
