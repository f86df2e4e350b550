# mixmatch_model: data layer, neural-network engine, GAN, metrics.
# Depends on Eigen, abseil and libcrypto (SHA-256) only, so training and its tests build
# without the service.
find_package(OpenSSL REQUIRED)
file(GLOB MIXMATCH_MODEL_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/*/*.cc)
list(REMOVE_ITEM MIXMATCH_MODEL_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/data/scene_reader.cc)
add_library(mixmatch_model STATIC ${MIXMATCH_MODEL_SOURCES})
target_include_directories(mixmatch_model PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mixmatch_model PUBLIC
  Eigen3::Eigen
  absl::status absl::statusor absl::strings absl::str_format absl::span
  absl::flat_hash_map absl::flat_hash_set
  OpenSSL::Crypto Threads::Threads)

# mixmatch_scene: leaders from glTF, FBX and COLLADA scenes (data/scene_reader.h) through assimp,
# kept out of mixmatch_model so that the model layer needs Eigen and abseil only.
find_package(assimp CONFIG REQUIRED)
add_library(mixmatch_scene STATIC data/scene_reader.cc)
target_link_libraries(mixmatch_scene PUBLIC mixmatch_model PRIVATE assimp::assimp)
