#include "model/gan/generator_config.h"

#include "absl/strings/str_cat.h"
#include "model/nn/bone_fk.h"
#include "model/util/json_fields.h"

namespace mixmatch::gan {

const char* LabelPlacementName(LabelPlacement p) {
  switch (p) {
    case LabelPlacement::kSixthStream:
      return "sixth_stream";
    case LabelPlacement::kWholeBody:
      return "whole_body";
    case LabelPlacement::kNone:
      return "none";
  }
  return "?";
}

absl::StatusOr<LabelPlacement> ParseLabelPlacement(const std::string& name) {
  for (LabelPlacement p :
       {LabelPlacement::kSixthStream, LabelPlacement::kWholeBody, LabelPlacement::kNone}) {
    if (name == LabelPlacementName(p)) return p;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unknown label placement '", name, "' (sixth_stream, whole_body, none)"));
}

GeneratorConfig GeneratorConfig::Online(int window, int lookahead) {
  GeneratorConfig c;
  c.causal = true;
  c.stream_hidden = 80;  // one direction of 80 keeps E = 480 as offline
  c.window = window;
  c.lookahead = lookahead;
  c.init_decoder_from_encoder = false;  // the encoder's final state lies in the future
  return c;
}

int GeneratorConfig::num_streams() const {
  return static_cast<int>(parts.size()) + (label == LabelPlacement::kNone ? 0 : 1);
}

int GeneratorConfig::stream_input_dim(int k) const {
  if (k < static_cast<int>(parts.size())) return 3 * static_cast<int>(parts[k].size());
  return label == LabelPlacement::kWholeBody ? 3 * num_joints + num_classes : num_classes;
}

std::string GeneratorConfig::stream_name(int k) const {
  if (k < static_cast<int>(parts.size())) return absl::StrCat("part", k);
  return label == LabelPlacement::kWholeBody ? "whole_body" : "label";
}

int GeneratorConfig::encoder_dim() const {
  return num_streams() * (causal ? stream_hidden : 2 * stream_hidden);
}

int GeneratorConfig::decoder_dim() const {
  return decoder_units > 0 ? decoder_units : encoder_dim();
}

absl::Status GeneratorConfig::Validate() const {
  auto bad = [](const std::string& m) { return absl::InvalidArgumentError("generator: " + m); };
  if (num_joints <= 0) return bad("num_joints must be positive");
  if (parts.empty()) return bad("parts must not be empty");
  for (const auto& part : parts) {
    if (part.empty()) return bad("a part has no joints");
    for (int j : part) {
      if (j < 0 || j >= num_joints) return bad(absl::StrCat("part joint ", j, " out of range"));
    }
  }
  if (label != LabelPlacement::kNone && num_classes <= 0) {
    return bad("num_classes must be positive");
  }
  if (stream_dense_extra < 0) return bad("stream_dense_extra must be >= 0");
  if (stream_hidden <= 0) return bad("stream_hidden must be positive");
  if (decoder_units < 0 || attention_units < 0) return bad("decoder sizes must be >= 0");
  if (preroll < 0 || preroll > 64) return bad("preroll must be in [0, 64]");
  if (exact_bones()) {
    std::vector<int> order;
    if (static_cast<int>(bone_parents.size()) != num_joints) {
      return bad(absl::StrCat("bone_parents needs ", num_joints, " entries"));
    }
    if (auto s = nn::BoneFkOrder(bone_parents, &order); !s.ok())
      return bad(std::string(s.message()));
    if (static_cast<int>(rest_bones.size()) != num_joints) {
      return bad(absl::StrCat("rest_bones needs ", num_joints, " entries"));
    }
    for (int j = 0; j < num_joints; ++j) {
      if (bone_parents[j] >= 0 && !(rest_bones[j] > 0 && rest_bones[j] < 100)) {
        return bad(absl::StrCat("rest_bones[", j, "] must be in (0, 100)"));
      }
    }
  }
  if (window < 0 || lookahead < 0) return bad("window and lookahead must be >= 0");
  if (lookahead > 0 && window == 0) return bad("lookahead needs a local window (window > 0)");
  if (init_decoder_from_encoder && decoder_dim() != encoder_dim()) {
    return bad(absl::StrCat("init_decoder_from_encoder needs decoder_units (", decoder_dim(),
                            ") == encoder channels (", encoder_dim(), ")"));
  }
  return absl::OkStatus();
}

namespace {

template <typename F, typename C>
void Fields(F& f, C& c) {
  f.Int("num_joints", &c.num_joints);
  f.IntLists("parts", &c.parts);
  f.Int("num_classes", &c.num_classes);
  f.Enum("label", &c.label, LabelPlacementName, ParseLabelPlacement);
  f.Bool("stream_dense", &c.stream_dense);
  f.Int("stream_dense_extra", &c.stream_dense_extra);
  f.Int("stream_hidden", &c.stream_hidden);
  f.Bool("causal", &c.causal);
  f.Int("decoder_units", &c.decoder_units);
  f.Int("attention_units", &c.attention_units);
  f.Int("window", &c.window);
  f.Int("lookahead", &c.lookahead);
  f.Bool("init_decoder_from_encoder", &c.init_decoder_from_encoder);
  f.Int("preroll", &c.preroll, /*write=*/c.preroll > 0);
  f.Ints("bone_parents", &c.bone_parents, /*write=*/c.exact_bones());
  f.Floats("rest_bones", &c.rest_bones, /*write=*/c.exact_bones());
}

}  // namespace

Json GeneratorConfig::ToJson() const {
  JsonWriter w;
  Fields(w, *this);
  return w.Take();
}

absl::StatusOr<GeneratorConfig> GeneratorConfig::FromJson(const Json& j) {
  GeneratorConfig c;
  JsonFields f(j, "generator");
  Fields(f, c);
  if (auto s = f.Finish(); !s.ok()) return s;
  if (auto s = c.Validate(); !s.ok()) return s;
  return c;
}

// ---------------------------------------------------------------------------------------------

}  // namespace mixmatch::gan
