#!/usr/bin/env bash
# Copies what the build needs from this Debian machine into .deps/ (git-ignored),
# for building on a machine that has no package manager, and packs that folder as
# .deps-carry/deps.tar.xz (about 7 MB, half of .deps) for the GPU machine: carry .deps-carry with the
# device tool, whose working tree (the repository's records, about 55 MB, included) may be 64 MiB;
# scripts/gpu_check.sh unpacks it there.
#   include/          the header-only dependencies (fmt, toml++, CLI11, nlohmann-json)
#   googletest/       GoogleTest's sources (without its own tests, samples and docs)
#   openblas/         OpenBLAS for the CPU engine: its headers, a CMake package
#                     (find_package(OpenBLAS)), and its shared libraries with
#                     libgfortran as openblas-libs.tar.xz (36 MB unpacked, 4.5 MB so);
#                     scripts/gpu_check.sh unpacks them into openblas/lib.
#   mujoco/           Debian's MuJoCo 2.2.2 for the MuJoCo tasks: its headers, libmujoco and what it links
#                     (libccd, liblodepng, libqhull_r, libtinyxml2), and a CMake package
#                     (find_package(mujoco): mujoco::mujoco)
set -euo pipefail
cd "$(dirname "$0")/.."
rm -rf .deps && mkdir -p .deps/include .deps/openblas/include .deps/openblas/lib/cmake/openblas
cp -r /usr/include/fmt /usr/include/toml++ /usr/include/CLI /usr/include/nlohmann .deps/include/
cp -r /usr/src/googletest .deps/googletest
rm -rf .deps/googletest/*/test .deps/googletest/*/samples .deps/googletest/*/docs

blas_include=/usr/include/x86_64-linux-gnu/openblas-pthread
blas_lib=$(readlink -f /usr/lib/x86_64-linux-gnu/openblas-pthread/libopenblas.so.0)
cp "$blas_include"/cblas.h "$blas_include"/openblas_config.h .deps/openblas/include/
libs=$(mktemp -d)
cp "$blas_lib" "$libs/libopenblas.so.0"
for l in libgfortran.so.5 libquadmath.so.0; do cp "$(readlink -f /usr/lib/x86_64-linux-gnu/$l)" "$libs/$l"; done
tar -C "$libs" -cJf .deps/openblas/openblas-libs.tar.xz .
rm -rf "$libs"
version=$(sed -n 's/^SET(OpenBLAS_VERSION "\(.*\)")/\1/p' /usr/lib/x86_64-linux-gnu/openblas-pthread/cmake/openblas/OpenBLASConfig.cmake)
cat > .deps/openblas/lib/cmake/openblas/OpenBLASConfig.cmake <<EOF
# Debian's OpenBLAS $version, staged by scripts/stage_deps.sh.
get_filename_component(_openblas_root "\${CMAKE_CURRENT_LIST_DIR}/../../.." ABSOLUTE)
set(OpenBLAS_VERSION "$version")
set(OpenBLAS_INCLUDE_DIRS "\${_openblas_root}/include")
set(OpenBLAS_LIBRARIES "\${_openblas_root}/lib/libopenblas.so.0")
EOF
mkdir -p .deps/mujoco/include .deps/mujoco/lib/cmake/mujoco
cp -r /usr/include/mujoco .deps/mujoco/include/
for l in libmujoco.so.2.2.2 libccd.so.2 liblodepng.so.0 libqhull_r.so.8.0 libtinyxml2.so.9; do
  cp "$(readlink -f /usr/lib/x86_64-linux-gnu/$l)" ".deps/mujoco/lib/$l"
done
cat > .deps/mujoco/lib/cmake/mujoco/mujocoConfig.cmake <<'EOF'
# Debian's MuJoCo 2.2.2, staged by scripts/stage_deps.sh: the library and the headers of its C API.
get_filename_component(_mujoco_root "${CMAKE_CURRENT_LIST_DIR}/../../.." ABSOLUTE)
set(mujoco_VERSION "2.2.2")
if(NOT TARGET mujoco::mujoco)
  add_library(mujoco::mujoco SHARED IMPORTED)
  set_target_properties(mujoco::mujoco PROPERTIES
    IMPORTED_LOCATION "${_mujoco_root}/lib/libmujoco.so.2.2.2"
    IMPORTED_SONAME "libmujoco.so.2.2.2"
    INTERFACE_INCLUDE_DIRECTORIES "${_mujoco_root}/include")
endif()
EOF
mkdir -p .deps-carry
tar -cJf .deps-carry/deps.tar.xz .deps
du -sh .deps .deps-carry/deps.tar.xz
