#include "tools/train/gallery_command.h"

#include <algorithm>
#include <filesystem>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "model/data/sbu_reader.h"
#include "model/gan/trainer.h"
#include "model/serving/generator_file.h"
#include "model/util/file.h"
#include "tools/train/command.h"
#include "tools/train/geometry.h"
#include "viz/render.h"
#include "viz/write.h"

namespace mixmatch::tools {
namespace {

constexpr char kUsage[] =
    "usage: mixmatch-train gallery --checkpoint FILE --sbu DIR --out DIR [--subject K]\n"
    "                              [--size WxH]\n"
    "  GIFs and PNG strips of the model's followers on the leaders of subject K (default 1):\n"
    "  one per class (recorded follower beside the generated one), a mix, a negative label\n"
    "  and other classes on one leader; DIR/README.md lists them.\n";

struct Panel {
  std::string caption;
  std::vector<std::pair<int, float>> label;  // (label index, value); empty: the real follower
};

struct Entry {
  std::string file;   // stem
  std::string title;  // caption of the row
  std::string seq;    // sequence id
};

}  // namespace

int RunGalleryCommand(const std::vector<std::string>& argv, std::ostream& out, std::ostream& err) {
  auto cl = ParseCommandLine(argv, {"checkpoint", "sbu", "out", "subject", "size"}, {"help"},
                             kUsage, out, err);
  if (!cl.args) return cl.exit_code;
  auto& args = cl.args;
  if (args->Get("checkpoint").empty() || args->Get("sbu").empty() || args->Get("out").empty()) {
    err << kUsage;
    return 2;
  }
  auto subject = args->GetInt("subject", 1);
  if (!subject.ok()) return Fail(err, subject.status());
  viz::RenderOptions ro;
  ro.panel_width = ro.panel_height = 240;
  ro.columns = 6;
  if (args->Has("size")) {
    std::vector<std::string> wh = absl::StrSplit(args->Get("size"), 'x');
    if (wh.size() != 2 || !absl::SimpleAtoi(wh[0], &ro.panel_width) ||
        !absl::SimpleAtoi(wh[1], &ro.panel_height)) {
      err << "error: --size must be WIDTHxHEIGHT\n";
      return 2;
    }
  }
  if (auto s = ro.Validate(); !s.ok()) return Fail(err, s);

  auto loaded = serving::ReadGenerator(args->Get("checkpoint"));
  if (!loaded.ok()) return Fail(err, loaded.status());
  const gan::TrainConfig& config = loaded->config;
  const gan::GeneratorParams<float>& g = loaded->params;
  auto data = LoadModelData(args->Get("sbu"), config);
  if (!data.ok()) return Fail(err, data.status());
  const std::vector<std::string>& names = SbuClassNames();
  auto class_name = [&](int k) { return names[config.class_ids[k] - 1]; };
  const int N = static_cast<int>(config.class_ids.size());
  // The first sequence (by id) of each label index with the subject.
  std::vector<int> first(N, -1);
  for (int i = 0; i < static_cast<int>(data->seqs.size()); ++i) {
    const MotionSequence& s = data->seqs[i];
    if (s.role_swapped || (s.subject_a != *subject && s.subject_b != *subject)) continue;
    const int k = config.LabelIndex(s.class_id);
    if (k >= 0 && (first[k] < 0 || s.id < data->seqs[first[k]].id)) first[k] = i;
  }
  auto index_of = [&](const std::string& name) {
    for (int k = 0; k < N; ++k) {
      if (class_name(k) == name) return k;
    }
    return -1;
  };

  std::error_code ec;
  std::filesystem::create_directories(args->Get("out"), ec);
  if (ec) return Fail(err, absl::InternalError(args->Get("out") + ": " + ec.message()));
  std::vector<Entry> entries;
  // One picture: the sequence's leader, and a panel per label (or the real follower).
  auto picture = [&](const std::string& stem, const std::string& title, int i,
                     const std::vector<Panel>& panels) -> absl::Status {
    viz::Scene scene;
    const MotionSequence& s = data->seqs[i];
    scene.title = absl::StrCat(s.id, ": ", title);
    scene.joint_names = s.skeleton->joint_names();
    scene.parents = s.skeleton->parents();
    scene.fps = s.fps;
    scene.leader = ToCameraMetres(*data, i, s.leader_frames());
    for (const Panel& p : panels) {
      if (p.label.empty()) {
        scene.followers.push_back(
            {p.caption, ToCameraMetres(*data, i, s.follower_frames()), viz::kRealFollowerColor});
        continue;
      }
      gan::Mat label = gan::Mat::Zero(1, N);
      for (auto [k, v] : p.label) label(0, k) = v;
      auto f = gan::GenerateFollowers(config, g, data->seqs, {i}, &label);
      if (!f.ok()) return f.status();
      scene.followers.push_back(
          {p.caption, ToCameraMetres(*data, i, (*f)[0]), viz::kFollowerColor});
    }
    const std::string base = args->Get("out") + "/" + stem;
    if (auto st = viz::WritePicture(base + ".gif", scene, ro); !st.ok()) return st;
    if (auto st = viz::WritePicture(base + ".png", scene, ro); !st.ok()) return st;
    entries.push_back({stem, title, s.id});
    out << "wrote " << base << ".gif and .png (" << s.id << ", " << panels.size() << " panels)\n";
    return absl::OkStatus();
  };
  for (int k = 0; k < N; ++k) {
    if (first[k] < 0) {
      out << "note: no sequence of " << class_name(k) << " with subject " << *subject << "\n";
      continue;
    }
    if (auto s = picture(class_name(k), class_name(k) + ": recorded and generated", first[k],
                         {{"real", {}}, {"generated: " + class_name(k), {{k, 1.f}}}});
        !s.ok()) {
      return Fail(err, s);
    }
  }
  const int shake = index_of("shaking_hands"), hug = index_of("hugging"),
            push = index_of("pushing"), punch = index_of("punching"), kick = index_of("kicking"),
            exchange = index_of("exchanging");
  if (shake >= 0 && hug >= 0 && first[shake] >= 0) {
    if (auto s =
            picture("mix-shaking_hands-hugging", "mix: shaking hands and hugging", first[shake],
                    {{"shaking_hands", {{shake, 1.f}}},
                     {"shaking_hands=1,hugging=1", {{shake, 1.f}, {hug, 1.f}}},
                     {"hugging", {{hug, 1.f}}}});
        !s.ok()) {
      return Fail(err, s);
    }
  }
  if (push >= 0 && first[push] >= 0) {
    if (auto s =
            picture("negative-pushing", "negative: pushing = 1 and -1", first[push],
                    {{"real", {}}, {"pushing=1", {{push, 1.f}}}, {"pushing=-1", {{push, -1.f}}}});
        !s.ok()) {
      return Fail(err, s);
    }
  }
  if (punch >= 0 && kick >= 0 && exchange >= 0 && first[punch] >= 0) {
    if (auto s = picture("classes-on-punching", "other classes on a punching leader", first[punch],
                         {{"punching", {{punch, 1.f}}},
                          {"kicking", {{kick, 1.f}}},
                          {"exchanging", {{exchange, 1.f}}}});
        !s.ok()) {
      return Fail(err, s);
    }
  }
  std::string md = absl::StrCat(
      "# Gallery: ", std::filesystem::path(args->Get("checkpoint")).parent_path().string(),
      "\n\nLeaders of validation subject ", *subject,
      " (not seen in training), blue; recorded followers green; followers generated by the "
      "model orange, each beside its own copy of the leader. The GIFs play at the data's 15 "
      "fps; each PNG strip shows six frames from first to last. Made by `scripts/make-gallery.sh`, "
      "that is\n\n"
      "    mixmatch-train gallery --checkpoint ",
      args->Get("checkpoint"), " --sbu SBU --out ", args->Get("out"), "\n\n");
  for (const Entry& e : entries) {
    absl::StrAppend(&md, "## ", e.title, " (`", e.seq, "`)\n\n![", e.title, "](", e.file,
                    ".gif)\n\n[frames](", e.file, ".png)\n\n");
  }
  if (auto s = WriteFileAtomic(args->Get("out") + "/README.md", md); !s.ok()) return Fail(err, s);
  out << "wrote " << args->Get("out") << "/README.md (" << entries.size() << " pictures)\n";
  return 0;
}

}  // namespace mixmatch::tools
