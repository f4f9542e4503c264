find_package(GTest REQUIRED)
add_executable(meso_tests
  params_test.cpp
  mesh_test.cpp
  shell_test.cpp
  volume_test.cpp
  cpu_texels_test.cpp
  shading_test.cpp
  visibility_test.cpp
  render_test.cpp
  shadow_test.cpp
  image_test.cpp
  cli_test.cpp
  scene_file_test.cpp
  filter_test.cpp
  nrrd_test.cpp
  vdb_test.cpp
  motion_test.cpp
  passes_test.cpp
  prefix_test.cpp
)
if(MESO_GL)
  target_sources(meso_tests PRIVATE gl_test.cpp)
endif()
target_include_directories(meso_tests PRIVATE ${PROJECT_SOURCE_DIR}/src ${OPENVDB_INCLUDE_DIR})
target_link_libraries(meso_tests PRIVATE PkgConfig::STB)  # (the slice tests write PNGs)
target_link_libraries(meso_tests PRIVATE meso::meso GTest::gtest_main TBB::tbb ZLIB::ZLIB ${OPENVDB_LIBRARY} nlohmann_json::nlohmann_json OpenEXR::OpenEXR meso_warnings meso_flags)
target_compile_definitions(meso_tests PRIVATE
  MESO_EXE="$<TARGET_FILE:meso_cli>"
  MESO_ASSIMP_MODELS="/usr/share/assimp/models"
  MESO_SCENES_DIR="${PROJECT_SOURCE_DIR}/scenes")
add_dependencies(meso_tests meso_cli)
include(GoogleTest)
gtest_discover_tests(meso_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

# The installed package: a program built against it with find_package(meso) and no -march flags
# renders the same image as the command.
set(consumer_link_flags "")
if(MESO_SANITIZE)
  set(consumer_link_flags "-fsanitize=address,undefined")
  target_compile_definitions(meso_tests PRIVATE MESO_SANITIZE_BUILD=1)
endif()
add_test(NAME Install.AProgramBuiltAgainstThePackageRendersAsTheCommand
         COMMAND ${CMAKE_COMMAND} -DBUILD=${PROJECT_BINARY_DIR} -DSOURCE=${CMAKE_CURRENT_SOURCE_DIR}/install
                 -DMESO=$<TARGET_FILE:meso_cli> -DWORK=${CMAKE_CURRENT_BINARY_DIR}/install-test
                 -DLINK_FLAGS=${consumer_link_flags} -P ${CMAKE_CURRENT_SOURCE_DIR}/install/run.cmake)
set_tests_properties(Install.AProgramBuiltAgainstThePackageRendersAsTheCommand PROPERTIES TIMEOUT 300)

# The shading maths shared with the OpenGL renderer's shaders compiles as GLSL 4.50 (glslang-tools,
# installed by scripts/install-deps.sh).
find_program(MESO_GLSLANG glslangValidator)
if(MESO_GLSLANG)
  add_test(NAME SharedShading.TheHeaderCompilesAsGlsl450
           COMMAND ${CMAKE_COMMAND} -DVALIDATOR=${MESO_GLSLANG}
                   -DHEADER=${PROJECT_SOURCE_DIR}/include/meso/shading_math.h
                   -DMAIN=${CMAKE_CURRENT_SOURCE_DIR}/glsl/shading_math_main.frag
                   -DOUT=${CMAKE_CURRENT_BINARY_DIR}/shading_math_test.frag
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/glsl/compile.cmake)
else()
  message(STATUS "meso: no glslangValidator; the test that shading_math.h compiles as GLSL is left out")
endif()

# Every model file of assimp-testmodels renders or fails with a clear error: none crashes or hangs
# (about two minutes on two cores; left out of the scalar and sanitizer builds, which run the same
# loader code on the files the unit tests pick).
option(MESO_MODEL_SWEEP "Render every model file of assimp-testmodels in the test suite" ON)
if(MESO_MODEL_SWEEP)
  add_test(NAME Models.EveryFileOfAssimpTestmodelsRendersOrFailsCleanly
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/model_sweep.sh $<TARGET_FILE:meso_cli> /usr/share/assimp/models 309)
  set_tests_properties(Models.EveryFileOfAssimpTestmodelsRendersOrFailsCleanly PROPERTIES TIMEOUT 1200)
endif()
