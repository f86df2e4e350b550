#include "tools/train/strips.h"

#include <algorithm>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "viz/write.h"

namespace mixmatch::tools {

absl::StatusOr<Strips> WriteAfdStrips(const std::string& dir,
                                      const std::vector<EvaluatedSequence>& seqs,
                                      const std::vector<int>& class_ids,
                                      const std::vector<std::string>& class_names,
                                      const Skeleton& skeleton) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return absl::InternalError(absl::StrCat(dir, ": ", ec.message()));
  viz::RenderOptions ro;
  ro.panel_width = ro.panel_height = 200;
  ro.columns = 6;
  Strips out;
  for (size_t k = 0; k < class_ids.size(); ++k) {
    std::vector<const EvaluatedSequence*> of;
    for (const EvaluatedSequence& s : seqs) {
      if (s.class_id == class_ids[k]) of.push_back(&s);
    }
    if (of.empty()) continue;
    std::stable_sort(
        of.begin(), of.end(),
        [](const EvaluatedSequence* a, const EvaluatedSequence* b) { return a->afd < b->afd; });
    struct Pick {
      const char* rank;
      size_t at;
    };
    std::vector<Pick> picks = {{"best", 0}};
    if (of.size() >= 3) picks.push_back({"median", of.size() / 2});
    if (of.size() >= 2) picks.push_back({"worst", of.size() - 1});
    absl::StrAppend(&out.markdown, "**", class_names[k], "**\n\n");
    for (const Pick& p : picks) {
      const EvaluatedSequence& s = *of[p.at];
      viz::Scene scene;
      scene.title = absl::StrFormat("%s %s: %s, AFD %.3f", class_names[k], p.rank, s.id, s.afd);
      scene.joint_names = skeleton.joint_names();
      scene.parents = skeleton.parents();
      scene.fps = 15;
      scene.leader = *s.leader;
      scene.followers.push_back({"real", *s.truth, viz::kRealFollowerColor});
      scene.followers.push_back({"generated", *s.generated, viz::kFollowerColor});
      const std::string file = absl::StrCat(class_names[k], "-", p.rank, ".png");
      if (auto st = viz::WritePicture(dir + "/" + file, scene, ro); !st.ok()) return st;
      Json j = Json::Object();
      j.set("class", class_names[k]);
      j.set("rank", p.rank);
      j.set("id", s.id);
      j.set("afd", s.afd);
      j.set("file", file);
      out.index.push_back(std::move(j));
      absl::StrAppendFormat(&out.markdown, "%s `%s`, AFD %.3f:\n\n![%s %s](%s)\n\n", p.rank, s.id,
                            s.afd, class_names[k], p.rank, file);
    }
  }
  return out;
}

}  // namespace mixmatch::tools
