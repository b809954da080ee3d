# googletest: Debian's package, else the sources (Debian's /usr/src/googletest
# or a staged copy in DDPG_DEPS_DIR/googletest, for the GPU machine).
find_package(GTest QUIET)
if(NOT TARGET GTest::gtest_main)
  set(_gtest_src "")
  foreach(dir ${DDPG_DEPS_DIR}/googletest /usr/src/googletest)
    if(EXISTS ${dir}/CMakeLists.txt AND _gtest_src STREQUAL "")
      set(_gtest_src ${dir})
    endif()
  endforeach()
  if(_gtest_src STREQUAL "")
    message(FATAL_ERROR "ddpg: googletest not found: install libgtest-dev or stage its sources")
  endif()
  set(INSTALL_GTEST OFF CACHE BOOL "" FORCE)
  add_subdirectory(${_gtest_src} ${CMAKE_BINARY_DIR}/googletest EXCLUDE_FROM_ALL)
  add_library(GTest::gtest_main ALIAS gtest_main)
endif()
include(GoogleTest)

add_executable(env_tests env_test.cpp mujoco_test.cpp)
target_link_libraries(env_tests PRIVATE ddpg_envs GTest::gtest_main)
# mujoco_test.cpp reads MuJoCo's C API itself (Debian's headers sit on the default path; a staged copy does not).
if(TARGET mujoco::mujoco)
  target_link_libraries(env_tests PRIVATE mujoco::mujoco)
endif()
gtest_discover_tests(env_tests DISCOVERY_TIMEOUT 60)

add_executable(ddpg_tests
  config_test.cpp
  networks_test.cpp
  replay_buffer_test.cpp
  exploration_test.cpp
  reference_update_test.cpp
  policy_test.cpp
  statistics_test.cpp
  study_report_test.cpp
  study_plan_test.cpp
  cpu_engine_test.cpp
  update_math_test.cpp
  batched_ddpg_test.cpp
  cuda_test.cpp
  group_cores_test.cpp)
target_link_libraries(ddpg_tests PRIVATE ddpg_core ddpg_study ddpg_dep_toml GTest::gtest_main)
target_compile_definitions(ddpg_tests PRIVATE DDPG_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
if(DDPG_USE_PCH)
  target_precompile_headers(ddpg_tests PRIVATE <torch/torch.h>)
endif()
gtest_discover_tests(ddpg_tests DISCOVERY_TIMEOUT 120
  PROPERTIES ENVIRONMENT "DDPG_TEST_TMP=${CMAKE_BINARY_DIR}/test-tmp")

# End-to-end tests of the `ddpg` program (bad input, replay parity, training
# smoke and determinism, eval, Python interop).
# Debian's /usr/bin/python3 has python3-torch; elsewhere pass -DDDPG_PYTHON=...
if(NOT DDPG_PYTHON)
  message(FATAL_ERROR "ddpg: the tests need python3 (pass -DDDPG_PYTHON=...)")
endif()
foreach(script cli_test env_parity_test train_test policy_python_test resume_test study_test disk_full_test group_test slurm_test
               numbers_test)
  add_test(NAME ${script}
    COMMAND ${DDPG_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/${script}.py
            --ddpg $<TARGET_FILE:ddpg_cli> --tmp ${CMAKE_BINARY_DIR}/test-tmp/${script}
            --source ${PROJECT_SOURCE_DIR} --tests-binary $<TARGET_FILE:ddpg_tests>)
endforeach()
set_tests_properties(train_test policy_python_test resume_test study_test disk_full_test slurm_test
                     PROPERTIES TIMEOUT 600)
# A hang guard, not a speed check: group_test took 229 s on the 2-core CI machine, 368 s alone on the GPU
# machine's 16 cores and ran past 600 s there with a study training beside the suite (BENCHMARKS.md).
set_tests_properties(group_test PROPERTIES TIMEOUT 1200)
# The end-to-end tests take minutes each: started first, they no longer set the suite's wall at the end of a
# parallel run (on the H100 host, ctest -j 12 started study_test at about 215 s of 455).
set_tests_properties(cli_test study_test group_test resume_test train_test env_parity_test disk_full_test
                     numbers_test PROPERTIES COST 1000)
# REPRODUCTION.md's numbers against their records (scripts/check_numbers.py): every study restored and reported.
set_tests_properties(numbers_test PROPERTIES TIMEOUT 900)
if(DDPG_HAVE_RENDER)
  add_test(NAME render_test
    COMMAND ${DDPG_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/render_test.py
            --ddpg $<TARGET_FILE:ddpg_cli> --tmp ${CMAKE_BINARY_DIR}/test-tmp/render_test --source ${PROJECT_SOURCE_DIR})
endif()

# Install the package into a scratch prefix and build examples/controller
# against it with find_package(ddpg): proves the installed package works.
add_test(NAME installed_package_example
  COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${CMAKE_BINARY_DIR} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
          -DWORK_DIR=${CMAKE_BINARY_DIR}/test-tmp/installed -DDDPG=$<TARGET_FILE:ddpg_cli>
          -DTORCH_DIR=${Torch_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/installed_package_test.cmake)
set_tests_properties(installed_package_example PROPERTIES TIMEOUT 900)
