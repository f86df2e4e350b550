#include "model/data/motion_io.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace mixmatch {

std::string MotionToCsv(const MotionSequence& seq) {
  std::string out = "frame,person,joint,x,y,z\n";
  const auto& names = seq.skeleton->joint_names();
  const char* roles[2] = {"leader", "follower"};
  for (int t = 0; t < seq.num_frames(); ++t) {
    for (int r = 0; r < 2; ++r) {
      const Frames& p = r == 0 ? seq.leader_frames() : seq.follower_frames();
      for (int j = 0; j < seq.num_joints(); ++j) {
        absl::StrAppend(&out, absl::StrFormat("%d,%s,%s,%.6g,%.6g,%.6g\n", t, roles[r], names[j],
                                              p(t, 3 * j), p(t, 3 * j + 1), p(t, 3 * j + 2)));
      }
    }
  }
  return out;
}

Json MotionToJson(const MotionSequence& seq) {
  Json j = Json::Object();
  j.set("id", seq.id);
  j.set("class_id", seq.class_id);
  j.set("fps", seq.fps);
  j.set("units", seq.units == Units::kMetres ? "metres" : "sbu_raw");
  Json names = Json::Array(), parents = Json::Array();
  for (const std::string& n : seq.skeleton->joint_names()) names.push_back(n);
  for (int p : seq.skeleton->parents()) parents.push_back(p);
  j.set("joints", std::move(names));
  j.set("parents", std::move(parents));
  auto frames = [](const Frames& f) {
    Json rows = Json::Array();
    for (Eigen::Index t = 0; t < f.rows(); ++t) {
      Json row = Json::Array();
      for (Eigen::Index c = 0; c < f.cols(); ++c) row.push_back(static_cast<double>(f(t, c)));
      rows.push_back(std::move(row));
    }
    return rows;
  };
  j.set("leader", frames(seq.leader_frames()));
  j.set("follower", frames(seq.follower_frames()));
  return j;
}

}  // namespace mixmatch
