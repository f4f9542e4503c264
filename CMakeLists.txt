cmake_minimum_required(VERSION 3.22)
project(meso VERSION 0.1.0 LANGUAGES CXX
        DESCRIPTION "Meso-structure surface detail: semi-transparent 3D textures in a tetrahedral shell")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(MESO_BUILD_TESTS "Build the test suite" ON)
option(MESO_BUILD_BENCH "Build the Google Benchmark binary" ON)
option(MESO_NATIVE "Optimise for the building machine (-march=native); turn off for portable binaries" ON)
option(MESO_SANITIZE "Build with address and undefined-behaviour sanitizers" OFF)
option(MESO_FUZZ "Build libFuzzer targets (needs clang)" OFF)
option(MESO_GL "Build the OpenGL 4.5 renderer (libepoxy; headless through EGL)" ON)

find_program(MESO_CCACHE ccache)
if(MESO_CCACHE)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${MESO_CCACHE})
endif()

find_package(TBB CONFIG REQUIRED)
find_package(glm CONFIG REQUIRED)
find_package(assimp CONFIG REQUIRED)
find_package(Imath CONFIG REQUIRED)
find_package(OpenEXR CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json CONFIG REQUIRED)
find_package(PkgConfig REQUIRED)
find_package(ZLIB REQUIRED)
# OpenVDB (and NanoVDB's headers) for .vdb / .nvdb textures. Debian 12's FindOpenVDB.cmake asks for
# Boost's iostreams, which its headers do not need: the library and headers are found directly.
find_path(OPENVDB_INCLUDE_DIR openvdb/openvdb.h REQUIRED)
find_library(OPENVDB_LIBRARY openvdb REQUIRED)
find_path(NANOVDB_INCLUDE_DIR nanovdb/NanoVDB.h REQUIRED)
pkg_check_modules(STB REQUIRED IMPORTED_TARGET stb)
if(MESO_GL)
  pkg_check_modules(EPOXY REQUIRED IMPORTED_TARGET epoxy)
endif()

# Warnings live on their own interface target so that consumers of meso::meso do not inherit them.
add_library(meso_warnings INTERFACE)
target_compile_options(meso_warnings INTERFACE -Wall -Wextra -Wpedantic -Wno-unused-parameter)
add_library(meso_flags INTERFACE)
if(MESO_NATIVE)
  target_compile_options(meso_flags INTERFACE -march=native)
endif()
if(MESO_FUZZ)  # (coverage for the fuzzers in the library too)
  target_compile_options(meso_flags INTERFACE -fsanitize=fuzzer-no-link,address -fno-omit-frame-pointer)
  target_link_options(meso_flags INTERFACE -fsanitize=address)
endif()
if(MESO_SANITIZE)
  target_compile_options(meso_flags INTERFACE -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  target_link_options(meso_flags INTERFACE -fsanitize=address,undefined)
endif()

add_library(meso
  src/core/error.cpp
  src/core/params.cpp
  src/core/atomic_file.cpp
  src/core/numbered_files.cpp
  src/mesh/motion.cpp
  src/mesh/mesh.cpp
  src/mesh/orient.cpp
  src/mesh/uv.cpp
  src/mesh/refine.cpp
  src/mesh/generators.cpp
  src/mesh/load.cpp
  src/mesh/ply.cpp
  src/mesh/teapot.cpp
  src/shell/shell.cpp
  src/shell/clearance.cpp
  src/volume/volume.cpp
  src/volume/generators.cpp
  src/volume/procedural.cpp
  src/volume/nrrd.cpp
  src/volume/vdb.cpp
  src/visibility/sxmpvo.cpp
  src/visibility/oracle.cpp
  src/view/camera.cpp
  src/render/framebuffer.cpp
  src/render/shading.cpp
  src/render/shadow.cpp
  src/render/cpu/texels.cpp
  src/render/cpu/tiled.cpp
  src/render/cpu/march_segment.cpp
  src/render/cpu/march_packet.cpp
  src/render/cpu/opaque_packet.cpp
  src/render/cpu/cpu_renderer.cpp
  src/render/cpu/reference_renderer.cpp
  src/scene/scene.cpp
  src/scene/scene_file.cpp
  src/io/image.cpp
  src/io/vtu.cpp
)
if(MESO_GL)
  # The shaders: render/gl/shaders/ and the shared maths, embedded as strings (cmake/embed_shaders.cmake).
  set(meso_shader_sources
    kShadingMath=${CMAKE_CURRENT_SOURCE_DIR}/include/meso/shading_math.h
    kCommon=${CMAKE_CURRENT_SOURCE_DIR}/src/render/gl/shaders/common.glsl
    kShellCommon=${CMAKE_CURRENT_SOURCE_DIR}/src/render/gl/shaders/shell_common.glsl
    kShadow=${CMAKE_CURRENT_SOURCE_DIR}/src/render/gl/shaders/shadow.glsl
    kSurfaceVert=${CMAKE_CURRENT_SOURCE_DIR}/src/render/gl/shaders/surface.vert
    kSurfaceFrag=${CMAKE_CURRENT_SOURCE_DIR}/src/render/gl/shaders/surface.frag
    kShellVert=${CMAKE_CURRENT_SOURCE_DIR}/src/render/gl/shaders/shell.vert
    kShellFrag=${CMAKE_CURRENT_SOURCE_DIR}/src/render/gl/shaders/shell.frag
    kFullscreenVert=${CMAKE_CURRENT_SOURCE_DIR}/src/render/gl/shaders/fullscreen.vert
    kCompositeFrag=${CMAKE_CURRENT_SOURCE_DIR}/src/render/gl/shaders/composite.frag
    kShadowNodes=${CMAKE_CURRENT_SOURCE_DIR}/src/render/gl/shaders/shadow_nodes.comp
    kExact=${CMAKE_CURRENT_SOURCE_DIR}/src/render/gl/shaders/exact.comp)
  set(meso_shader_files "")
  foreach(entry IN LISTS meso_shader_sources)
    string(REGEX REPLACE "^[^=]*=" "" path "${entry}")
    list(APPEND meso_shader_files "${path}")
  endforeach()
  string(REPLACE ";" "|" meso_shader_arg "${meso_shader_sources}")
  add_custom_command(
    OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/gl_shaders.cpp
    COMMAND ${CMAKE_COMMAND} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/gl_shaders.cpp "-DSOURCES=${meso_shader_arg}"
            -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_shaders.cmake
    DEPENDS ${meso_shader_files} ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_shaders.cmake
    COMMENT "Embedding the OpenGL renderer's shaders" VERBATIM)
  target_sources(meso PRIVATE src/render/gl/gl_renderer.cpp ${CMAKE_CURRENT_BINARY_DIR}/gl_shaders.cpp)
  target_link_libraries(meso PRIVATE PkgConfig::EPOXY ${CMAKE_DL_LIBS})
  target_compile_definitions(meso PUBLIC MESO_HAS_GL=1)
else()
  target_sources(meso PRIVATE src/render/gl/no_gl.cpp)
endif()
add_library(meso::meso ALIAS meso)
target_include_directories(meso PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src ${OPENVDB_INCLUDE_DIR} ${NANOVDB_INCLUDE_DIR})
target_link_libraries(meso
  PUBLIC glm::glm
  PRIVATE TBB::tbb ZLIB::ZLIB ${OPENVDB_LIBRARY} assimp::assimp OpenEXR::OpenEXR Imath::Imath PkgConfig::STB nlohmann_json::nlohmann_json
          $<BUILD_INTERFACE:meso_warnings> $<BUILD_INTERFACE:meso_flags>)
target_compile_definitions(meso PUBLIC GLM_FORCE_XYZW_ONLY)
set_target_properties(meso PROPERTIES POSITION_INDEPENDENT_CODE ON)

# The command: options (main.cpp, the one file that includes CLI11) and one file per subcommand.
add_executable(meso_cli
  apps/meso/main.cpp
  apps/meso/scene_options.cpp
  apps/meso/render.cpp
  apps/meso/compare.cpp
  apps/meso/bench.cpp
  apps/meso/filter_check.cpp
  apps/meso/gallery.cpp
  apps/meso/generators.cpp
  apps/meso/shell.cpp
  apps/meso/sort.cpp
)
set_target_properties(meso_cli PROPERTIES OUTPUT_NAME meso)
# meso view: GLFW and Dear ImGui (Debian's libimgui-dev has the glfw and opengl3 backends in libimgui.a).
find_package(glfw3 CONFIG QUIET)
pkg_check_modules(IMGUI QUIET IMPORTED_TARGET imgui)
if(MESO_GL AND glfw3_FOUND AND IMGUI_FOUND)
  target_sources(meso_cli PRIVATE apps/meso/view.cpp)
  target_link_libraries(meso_cli PRIVATE glfw PkgConfig::IMGUI PkgConfig::EPOXY ${CMAKE_DL_LIBS})
else()
  target_sources(meso_cli PRIVATE apps/meso/no_view.cpp)
  message(STATUS "meso: no GLFW, Dear ImGui or OpenGL; meso view says so when run")
endif()
target_compile_definitions(meso_cli PRIVATE MESO_SCENES_DIR="${CMAKE_CURRENT_SOURCE_DIR}/scenes"
                                           MESO_VERSION="${PROJECT_VERSION}")
target_link_libraries(meso_cli PRIVATE meso::meso CLI11::CLI11 nlohmann_json::nlohmann_json TBB::tbb
                      meso_warnings meso_flags)
target_include_directories(meso_cli PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/apps)

if(MESO_FUZZ)
  # One libFuzzer target per reader of ours (fuzz/README.md); the corpora are kept in fuzz/corpus/.
  foreach(target fuzz_ply fuzz_nrrd fuzz_slices fuzz_scene fuzz_spec)
    add_executable(${target} fuzz/${target}.cpp)
    target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
    target_compile_options(${target} PRIVATE -fsanitize=fuzzer,address)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer,address)
    target_link_libraries(${target} PRIVATE meso::meso PkgConfig::STB)
  endforeach()
endif()

if(MESO_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(MESO_BUILD_BENCH)
  find_package(benchmark CONFIG QUIET)
  if(benchmark_FOUND)
    add_subdirectory(bench)
  endif()
endif()

# Installable CMake package: find_package(meso) then link meso::meso.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
install(TARGETS meso meso_warnings meso_flags EXPORT mesoTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(TARGETS meso_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/meso DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT mesoTargets NAMESPACE meso:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/meso)
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/mesoConfig.cmake.in [=[
@PACKAGE_INIT@
include(CMakeFindDependencyMacro)
find_dependency(glm CONFIG)
find_dependency(TBB CONFIG)
find_dependency(assimp CONFIG)
find_dependency(Imath CONFIG)
find_dependency(OpenEXR CONFIG)
find_dependency(nlohmann_json CONFIG)
find_dependency(ZLIB)
find_dependency(PkgConfig)
pkg_check_modules(STB REQUIRED IMPORTED_TARGET stb)
if(@MESO_GL@)
  pkg_check_modules(EPOXY REQUIRED IMPORTED_TARGET epoxy)
endif()
include("${CMAKE_CURRENT_LIST_DIR}/mesoTargets.cmake")
]=])
configure_package_config_file(${CMAKE_CURRENT_BINARY_DIR}/mesoConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/mesoConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/meso)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/mesoConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/mesoConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/mesoConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/meso)
