# A controller that embeds a trained policy, built against the INSTALLED
# ddpg package (cmake --install build --prefix PREFIX):
#   cmake -S examples/controller -B build-controller -DCMAKE_PREFIX_PATH=PREFIX
cmake_minimum_required(VERSION 3.18)
project(ddpg_controller LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 17)
find_package(ddpg REQUIRED)
add_executable(controller main.cpp)
target_link_libraries(controller PRIVATE ddpg::ddpg)
