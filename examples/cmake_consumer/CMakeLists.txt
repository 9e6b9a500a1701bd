# A controller project outside the generated folder that uses an installed model package.
#
#   cmake -S examples/cmake_consumer -B build/consumer -DCMAKE_PREFIX_PATH=/opt/ctl \
#         [-DMODEL=thesis_3dof] [-DCONSUMER_USE_PKGCONFIG=ON]
#   cmake --build build/consumer && build/consumer/consumer
#
# MODEL is the model's C name (the `name` of its description with '-' -> '_'); the
# package is what `make install PREFIX=/opt/ctl` or `cmake --install ... --prefix /opt/ctl`
# in the generated folder put there. By default it is found with find_package (CMake
# package config, imported target MODEL::MODEL); with CONSUMER_USE_PKGCONFIG=ON through
# pkg-config instead (PKG_CONFIG_PATH or CMAKE_PREFIX_PATH must lead to MODEL.pc).
cmake_minimum_required(VERSION 3.13)
project(modelgen_cmake_consumer C)

set(MODEL thesis_3dof CACHE STRING "C name of the installed modelgen model")
option(CONSUMER_USE_PKGCONFIG "find the model with pkg-config instead of find_package" OFF)

if(CONSUMER_USE_PKGCONFIG)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(MODELPKG REQUIRED IMPORTED_TARGET ${MODEL})
  set(MODEL_TARGET PkgConfig::MODELPKG)
else()
  find_package(${MODEL} 0.1 REQUIRED CONFIG)
  set(MODEL_TARGET ${MODEL}::${MODEL})
  message(STATUS "${MODEL}: modelgen ${${MODEL}_MODELGEN_VERSION}, digest ${${MODEL}_MODEL_DIGEST}")
endif()

string(TOUPPER "${MODEL}" MODEL_UC)
add_executable(consumer main.c)
target_compile_definitions(consumer PRIVATE MODEL=${MODEL} MODEL_UC=${MODEL_UC}
                           "MODEL_HEADER=\"${MODEL}_model.h\"")
target_link_libraries(consumer PRIVATE ${MODEL_TARGET})
set_target_properties(consumer PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
