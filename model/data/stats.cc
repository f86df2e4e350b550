#include "model/data/stats.h"

#include <algorithm>
#include <map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace mixmatch {
namespace {

std::string ClassName(const std::vector<std::string>& names, int id) {
  return id >= 1 && id <= static_cast<int>(names.size()) ? names[id - 1]
                                                         : absl::StrCat("class", id);
}

}  // namespace

Json DatasetStats(const std::vector<MotionSequence>& seqs, const LeaderReport& leaders,
                  const std::vector<std::string>& class_names,
                  const std::vector<int>& paper_classes) {
  struct Agg {
    int sequences = 0;
    int64_t frames = 0;
    int min_len = 1 << 30, max_len = 0;
  };
  auto add = [](Agg* a, int len) {
    ++a->sequences;
    a->frames += len;
    a->min_len = std::min(a->min_len, len);
    a->max_len = std::max(a->max_len, len);
  };
  auto to_json = [](const Agg& a) {
    Json j = Json::Object();
    j.set("sequences", a.sequences);
    j.set("frames", a.frames);
    j.set("min_frames", a.sequences ? a.min_len : 0);
    j.set("max_frames", a.max_len);
    j.set("mean_frames", a.sequences ? static_cast<double>(a.frames) / a.sequences : 0.0);
    return j;
  };
  Agg all, paper;
  std::map<int, Agg> per_class, per_subject;
  for (const MotionSequence& s : seqs) {
    if (s.role_swapped) continue;  // statistics describe the recorded data
    add(&all, s.num_frames());
    add(&per_class[s.class_id], s.num_frames());
    add(&per_subject[s.subject_a], s.num_frames());
    add(&per_subject[s.subject_b], s.num_frames());
    if (std::find(paper_classes.begin(), paper_classes.end(), s.class_id) != paper_classes.end()) {
      add(&paper, s.num_frames());
    }
  }
  Json out = to_json(all);
  Json classes = Json::Object();
  for (const auto& [id, agg] : per_class) {
    Json c = to_json(agg);
    c.set("id", id);
    classes.set(ClassName(class_names, id), std::move(c));
  }
  out.set("per_class", std::move(classes));
  Json subjects = Json::Object();
  for (const auto& [id, agg] : per_subject) {
    subjects.set(absl::StrFormat("s%02d", id), to_json(agg));
  }
  out.set("per_subject", std::move(subjects));
  Json p = to_json(paper);
  Json p_counts = Json::Array();
  for (int id : paper_classes)
    p_counts.push_back(per_class.count(id) ? per_class[id].sequences : 0);
  p.set("class_ids", [&] {
    Json ids = Json::Array();
    for (int id : paper_classes) ids.push_back(id);
    return ids;
  }());
  p.set("per_class_sequences", std::move(p_counts));
  out.set("paper_classes", std::move(p));
  Json lead = Json::Object();
  for (const auto& [id, c] : leaders.per_class) {
    Json l = Json::Object();
    l.set("person_a", c.person_a);
    l.set("person_b", c.person_b);
    l.set("overridden", c.overridden);
    if (c.cue_checked > 0) {
      l.set("cue_checked", c.cue_checked);
      l.set("cue_agrees", c.cue_agrees);
    }
    lead.set(ClassName(class_names, id), std::move(l));
  }
  out.set("leader_choice", std::move(lead));
  return out;
}

std::string FormatDatasetStats(const Json& stats) {
  auto num = [](const Json& j, const char* key) {
    const Json* v = j.find(key);
    return v && v->is_number() ? v->as_number() : 0.0;
  };
  std::string out = absl::StrFormat(
      "sequences %d, frames %d, length %d..%d (mean %.1f)\n",
      static_cast<int>(num(stats, "sequences")), static_cast<int>(num(stats, "frames")),
      static_cast<int>(num(stats, "min_frames")), static_cast<int>(num(stats, "max_frames")),
      num(stats, "mean_frames"));
  const Json* leaders = stats.find("leader_choice");
  absl::StrAppend(
      &out, absl::StrFormat("\n%-15s %9s %7s %8s %9s %9s %6s %10s\n", "class", "sequences",
                            "frames", "min-max", "leader A", "leader B", "fixed", "cue agrees"));
  if (const Json* classes = stats.find("per_class")) {
    for (const auto& [name, c] : classes->members()) {
      const Json* l = leaders ? leaders->find(name) : nullptr;
      const int checked = l ? static_cast<int>(num(*l, "cue_checked")) : 0;
      const std::string cue =
          checked > 0 ? absl::StrCat(static_cast<int>(num(*l, "cue_agrees")), "/", checked) : "-";
      absl::StrAppend(&out, absl::StrFormat("%-15s %9d %7d %4d-%-3d %9d %9d %6d %10s\n", name,
                                            static_cast<int>(num(c, "sequences")),
                                            static_cast<int>(num(c, "frames")),
                                            static_cast<int>(num(c, "min_frames")),
                                            static_cast<int>(num(c, "max_frames")),
                                            l ? static_cast<int>(num(*l, "person_a")) : 0,
                                            l ? static_cast<int>(num(*l, "person_b")) : 0,
                                            l ? static_cast<int>(num(*l, "overridden")) : 0, cue));
    }
  }
  absl::StrAppend(&out, absl::StrFormat("\n%-15s %9s %7s\n", "subject", "sequences", "frames"));
  if (const Json* subjects = stats.find("per_subject")) {
    for (const auto& [name, s] : subjects->members()) {
      absl::StrAppend(
          &out, absl::StrFormat("%-15s %9d %7d\n", name, static_cast<int>(num(s, "sequences")),
                                static_cast<int>(num(s, "frames"))));
    }
  }
  if (const Json* p = stats.find("paper_classes")) {
    absl::StrAppend(&out, absl::StrFormat("\npaper's six classes: %d sequences (",
                                          static_cast<int>(num(*p, "sequences"))));
    if (const Json* per = p->find("per_class_sequences")) {
      for (size_t i = 0; i < per->items().size(); ++i) {
        absl::StrAppend(&out, i ? ", " : "", static_cast<int>(per->items()[i].as_number()));
      }
    }
    absl::StrAppend(&out, ")\n");
  }
  return out;
}

}  // namespace mixmatch
