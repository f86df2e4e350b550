# The model, one library per layer, each seeing only the layers under it (cmake/layers.cmake):
#
#   util     files, JSON, SHA-256                         (abseil, libcrypto)
#   data     skeletons, motion files, normalisation       -> util (Eigen)
#   scene    glTF / FBX / COLLADA leaders through assimp  -> data
#   nn       tensors, layers, checkpoints                 -> util (Eigen)
#   gan      generator, discriminator, losses, training   -> nn, data
#   eval     metrics, recogniser, tables and charts       -> gan
#   serving  a checkpoint's generator, for inference      -> gan
#
# Training and its tests build without the service.
find_package(OpenSSL REQUIRED)
find_package(assimp CONFIG REQUIRED)

mixmatch_add_layer(mixmatch_util STATIC
  HEADERS model/util/*.h SOURCES model/util/*.cc
  DEPS absl::status absl::statusor absl::strings absl::str_format absl::flat_hash_set
       OpenSSL::Crypto)
mixmatch_add_layer(mixmatch_data STATIC
  HEADERS model/data/*.h SOURCES model/data/*.cc
  EXCLUDE model/data/scene_reader.h model/data/scene_reader.cc
  DEPS mixmatch_util Eigen3::Eigen absl::span absl::flat_hash_map absl::flat_hash_set)
# Kept out of mixmatch_data so that the model needs Eigen and abseil only.
mixmatch_add_layer(mixmatch_scene STATIC
  HEADERS model/data/scene_reader.h SOURCES model/data/scene_reader.cc
  DEPS mixmatch_data)
target_link_libraries(mixmatch_scene PRIVATE assimp::assimp)
mixmatch_add_layer(mixmatch_nn STATIC
  HEADERS model/nn/*.h SOURCES model/nn/*.cc
  DEPS mixmatch_util Eigen3::Eigen absl::span absl::flat_hash_map Threads::Threads)
mixmatch_add_layer(mixmatch_gan STATIC
  HEADERS model/gan/*.h SOURCES model/gan/*.cc
  DEPS mixmatch_nn mixmatch_data)
mixmatch_add_layer(mixmatch_eval STATIC
  HEADERS model/eval/*.h SOURCES model/eval/*.cc
  DEPS mixmatch_gan)
mixmatch_add_layer(mixmatch_serving STATIC
  HEADERS model/serving/*.h SOURCES model/serving/*.cc
  DEPS mixmatch_gan)
