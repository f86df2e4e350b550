# mixmatch_model: data layer, neural-network engine, GAN, metrics.
# Depends on Eigen and abseil only, so training and its tests build without the service.
file(GLOB MIXMATCH_MODEL_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/*/*.cc)
add_library(mixmatch_model STATIC ${MIXMATCH_MODEL_SOURCES})
target_include_directories(mixmatch_model PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(mixmatch_model PUBLIC
  Eigen3::Eigen
  absl::status absl::statusor absl::strings absl::str_format absl::span absl::flat_hash_map
  Threads::Threads)
