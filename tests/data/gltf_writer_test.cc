// model/data/gltf_writer.h: the GLB container (header, chunks, alignment) and the glTF it holds
// (nodes, skin, inverse bind matrices, mesh bound to the skin, one animation keyed per frame).
// Blender and three.js import the files in tests/tools/rigs_out_test.cc and
// tests/web/rig_loaders_test.mjs.
#include "model/data/gltf_writer.h"

#include <cstring>

#include "gtest/gtest.h"
#include "model/data/skeleton.h"
#include "model/util/json.h"
#include "tests/data/test_poses.h"

namespace mixmatch {
namespace {

uint32_t U32(const std::string& s, size_t at) {
  uint32_t v;
  std::memcpy(&v, s.data() + at, 4);
  return v;
}

TEST(GltfWriter, GlbContainerAndSkinnedAnimatedScene) {
  const Skeleton& s = Skeleton::Sbu15();
  auto glb = FormatGlb(s.joint_names(), s.parents(), testing::StandingSbu15(10, 0.25), 15);
  ASSERT_TRUE(glb.ok()) << glb.status();
  ASSERT_GT(glb->size(), 28u);
  EXPECT_EQ(U32(*glb, 0), 0x46546C67u);  // "glTF"
  EXPECT_EQ(U32(*glb, 4), 2u);
  EXPECT_EQ(U32(*glb, 8), glb->size());
  const uint32_t json_len = U32(*glb, 12);
  EXPECT_EQ(U32(*glb, 16), 0x4E4F534Au);  // JSON
  EXPECT_EQ(json_len % 4, 0u);
  const uint32_t bin_len = U32(*glb, 20 + json_len);
  EXPECT_EQ(U32(*glb, 24 + json_len), 0x004E4942u);  // BIN
  EXPECT_EQ(28 + json_len + bin_len, glb->size());
  auto j = Json::Parse(glb->substr(20, json_len));
  ASSERT_TRUE(j.ok()) << j.status();
  EXPECT_EQ(j->find("asset")->find("version")->as_string(), "2.0");
  // 15 joints + 4 connectors (TORSO's 3 children, NECK's 3) + the mesh node.
  const Json& nodes = *j->find("nodes");
  EXPECT_EQ(nodes.items().size(), 1u + 15 + 6);
  EXPECT_EQ(nodes.items()[1].find("name")->as_string(), "TORSO");
  const Json& skin = j->find("skins")->items()[0];
  EXPECT_EQ(skin.find("joints")->items().size(), 21u);
  const Json& accessors = *j->find("accessors");
  const Json& ibm =
      accessors.items()[static_cast<size_t>(skin.find("inverseBindMatrices")->as_number())];
  EXPECT_EQ(ibm.find("type")->as_string(), "MAT4");
  EXPECT_EQ(ibm.find("count")->as_number(), 21);
  const Json& prim = j->find("meshes")->items()[0].find("primitives")->items()[0];
  for (const char* a : {"POSITION", "JOINTS_0", "WEIGHTS_0"}) {
    EXPECT_NE(prim.find("attributes")->find(a), nullptr) << a;
  }
  const Json& pos =
      accessors
          .items()[static_cast<size_t>(prim.find("attributes")->find("POSITION")->as_number())];
  EXPECT_NE(pos.find("min"), nullptr);                // required for POSITION
  EXPECT_EQ(pos.find("count")->as_number(), 14 * 8);  // a box per bone of length > 0
  const Json& anim = j->find("animations")->items()[0];
  EXPECT_EQ(anim.find("channels")->items().size(), 1u + 21);  // root translation + rotations
  const Json& times = accessors.items()[static_cast<size_t>(
      anim.find("samplers")->items()[0].find("input")->as_number())];
  EXPECT_EQ(times.find("count")->as_number(), 10);
  // Tolerance: keyframe times are float32: 0.6 to ~6e-8
  EXPECT_NEAR(times.find("max")->items()[0].as_number(), 9.0 / 15, 1e-6);
  // Every buffer view lies inside the BIN chunk, 4-byte aligned.
  for (const Json& v : j->find("bufferViews")->items()) {
    const double off = v.find("byteOffset")->as_number(), len = v.find("byteLength")->as_number();
    EXPECT_EQ(static_cast<int64_t>(off) % 4, 0);
    EXPECT_LE(off + len, bin_len);
  }
}

TEST(GltfWriter, Rejects) {
  const Skeleton& s = Skeleton::Sbu15();
  EXPECT_FALSE(FormatGlb(s.joint_names(), s.parents(), testing::StandingSbu15(3), 0).ok());
  EXPECT_FALSE(FormatGlb(s.joint_names(), {}, testing::StandingSbu15(3), 15).ok());
  EXPECT_FALSE(FormatGlb({"A"}, {-1}, Frames::Zero(2, 3), 15).ok());  // no bone to draw
}

}  // namespace
}  // namespace mixmatch
